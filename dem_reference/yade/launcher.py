"""Run a YADE scene script headless with Debian's /usr/bin/python3, opening no network port.

Usage: /usr/bin/python3 _launcher.py SCRIPT [key=value ...]

The stock launcher (``yade``) always starts a TCP Python prompt and an XMLRPC server on all
interfaces; importing the ``yade`` package alone boots the engine without them. Any exception
in the script exits with code 1 (the stock launcher without -x exits 0).
This file must not import anything from the project: it runs under a different Python.
"""
import glob
import os
import sys
import traceback

# OpenMP reads this when libgomp loads, i.e. at "import yade": one thread, always.
os.environ["OMP_NUM_THREADS"] = "1"
# Debian installs the package under the architecture's library folder (yade-double on amd64,
# arm64, ...); DEM_YADE_PY names another place.
YADE_PY = os.environ.get("DEM_YADE_PY") or next(iter(sorted(glob.glob("/usr/lib/*/yade*/py"))), "")
if not YADE_PY or not os.path.isdir(YADE_PY):
    sys.stderr.write("YADE's Python package not found under /usr/lib/*/yade*/py (set DEM_YADE_PY)\n")
    sys.exit(1)
sys.path.insert(1, YADE_PY)


def main():
    if len(sys.argv) < 2:
        sys.stderr.write(__doc__)
        return 2
    script = sys.argv[1]
    sys.argv = [script] + sys.argv[2:]
    import builtins

    import yade  # noqa: F401  (boots the C++ plugins; yade.remote is never imported)

    # As the stock launcher does: YADE puts labelled engines into __builtins__ as attributes,
    # so it must be the module, not the dict runpy would give.
    namespace = {"__name__": "__main__", "__file__": script, "__builtins__": builtins}
    try:
        with open(script) as f:
            code = compile(f.read(), script, "exec")
        exec(code, namespace)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    except BaseException:
        traceback.print_exc()
        return 1
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # Skip the interpreter's teardown of YADE's C++ singletons: the result is already on disk.
    os._exit(code)
