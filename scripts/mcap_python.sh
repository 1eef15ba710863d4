# Sourced by scripts/bench.sh and scripts/peer_bench.sh (from the repository root): sets PYTHON
# to a python with the mcap packages of tests/python/requirements.txt, unless PYTHON is set
# already; the default is a venv in "$1"/venv, made on first use.
mcap_python() {
  if [ -z "${PYTHON:-}" ]; then
    if [ ! -x "$1/venv/bin/python" ]; then
      python3 -m venv "$1/venv"
      "$1/venv/bin/pip" install -q -r tests/python/requirements.txt
    fi
    PYTHON="$1/venv/bin/python"
  fi
}
