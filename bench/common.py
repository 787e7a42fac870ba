"""Set-up shared by the benchmark scripts: the peers' interpreter, numpy, the release build."""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def peers_python(given):
    """The peers' venv interpreter (created by bench/setup-peers.sh unless given)."""
    if given:
        return given
    venv = subprocess.run(["bash", os.path.join(ROOT, "bench", "setup-peers.sh")],
                          check=True, capture_output=True, text=True).stdout.strip()
    return os.path.join(venv, "bin", "python")


def numpy_or_reexec(py, script):
    """numpy, re-running `script` with the peers' interpreter when this one lacks it."""
    try:
        import numpy
        return numpy
    except ImportError:
        os.execv(py, [py, os.path.abspath(script), "--python", py] + sys.argv[1:])


def build():
    """Builds the release binary and returns its path; with SHAPECORR_EXE set, that binary
    instead (e.g. a copy, so that rebuilding during a long benchmark does not change it)."""
    exe = os.environ.get("SHAPECORR_EXE")
    if exe:
        if not os.path.isfile(exe):
            sys.exit(f"SHAPECORR_EXE={exe}: no such file")
        return exe
    subprocess.run(["cargo", "build", "--release", "-q"], cwd=ROOT, check=True)
    return os.path.join(ROOT, "target", "release", "shapecorr")
