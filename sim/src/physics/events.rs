//! Per-contact bookkeeping for the event log (physics.md §6): running integrals and the
//! hysteresis peak detector.
use super::vec::{Quat, V3};

/// A peak candidate: the state of the contact at a local maximum of F_n.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakSample {
    /// Normal force (N).
    pub force_n: f64,
    /// Time (s).
    pub time_s: f64,
    /// Overlap (m).
    pub overlap_m: f64,
    /// World normal, pointing from the other body into the apple.
    pub normal: V3,
    /// Orientation of the apple.
    pub q_apple: Quat,
    /// Orientation of the other apple (identity for walls).
    pub q_other: Quat,
    /// Whether the run was settling at that time.
    pub settling: bool,
}

/// Hysteresis peak detector **(ours)**. With h(F) = max(h_abs, h_frac·F): while rising, the
/// largest force so far is the candidate; once F < cand − h(cand) the candidate is emitted and
/// the detector tracks the minimum; when F > min + h(min) a new candidate starts. At contact end
/// an un-emitted candidate is emitted if it exceeds the last minimum by h(cand), or if no peak
/// has been emitted for the contact (and its force is positive).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakTracker {
    rising: bool,
    cand: Option<PeakSample>,
    min_f: f64,
    last_min: f64,
    /// Peaks emitted so far.
    pub count: u32,
}

impl Default for PeakTracker {
    fn default() -> Self {
        PeakTracker {
            rising: true,
            cand: None,
            min_f: 0.0,
            last_min: 0.0,
            count: 0,
        }
    }
}

/// Hysteresis settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hysteresis {
    /// Absolute part (N).
    pub abs_n: f64,
    /// Relative part.
    pub frac: f64,
}

impl Hysteresis {
    #[inline(always)]
    fn h(&self, f: f64) -> f64 {
        super::vec::larger(self.abs_n, self.frac * f)
    }
}

impl PeakTracker {
    /// Feed the force of one step; `sample` builds the full sample lazily (only when the force
    /// becomes a new candidate). Returns whether a peak is confirmed at this step; it is then
    /// [`PeakTracker::confirmed`] until the next call.
    #[inline(always)]
    pub fn update(
        &mut self,
        hy: Hysteresis,
        force_n: f64,
        sample: impl FnOnce() -> PeakSample,
    ) -> bool {
        if self.rising {
            let cand_f = match &self.cand {
                Some(c) => c.force_n,
                None => f64::NEG_INFINITY,
            };
            if force_n > cand_f {
                self.cand = Some(sample());
            } else if force_n < cand_f - hy.h(cand_f) {
                // The candidate stays in place (it is read only while rising, and replaced
                // when rising starts again), so confirming it moves no data.
                self.rising = false;
                self.min_f = force_n;
                self.count += 1;
                return true;
            }
        } else if force_n < self.min_f {
            self.min_f = force_n;
        } else if force_n > self.min_f + hy.h(self.min_f) {
            self.rising = true;
            self.last_min = self.min_f;
            self.cand = Some(sample());
        }
        false
    }

    /// The peak confirmed by the last [`PeakTracker::update`] that returned `true`.
    pub fn confirmed(&self) -> Option<&PeakSample> {
        if self.rising {
            None
        } else {
            self.cand.as_ref()
        }
    }

    /// At contact end: the candidate still to emit, if any.
    pub fn finish(&mut self, hy: Hysteresis) -> Option<PeakSample> {
        if !self.rising {
            return None;
        }
        let c = self.cand.take()?;
        if c.force_n > 0.0 && (self.count == 0 || c.force_n > self.last_min + hy.h(c.force_n)) {
            self.count += 1;
            Some(c)
        } else {
            None
        }
    }
}

/// Running integrals of one contact. `repr(C)`: the AVX2 plain laws of the world load and
/// store it as one row of four.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct ContactStats {
    /// Largest normal force (N).
    pub max_force_n: f64,
    /// ∫ F_n dt (N s).
    pub impulse_n_s: f64,
    /// Largest overlap (m).
    pub max_overlap_m: f64,
    /// ∫ F_damp·δ̇ dt (J), with F_damp the damping part of the force actually applied.
    pub dissipated_j: f64,
}
