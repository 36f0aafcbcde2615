"""Print, as a CMake list, the ``cmeel.prefix`` folders of the wheels the extension builds against.

Run by CMakeLists.txt with the build's Python (pip's isolated build environment, where the
pinned ``pin``/``coal``/``proxsuite``/``cmeel-eigen``/``cmeel-urdfdom-headers`` wheels live).
"""
import importlib.metadata as md
import sys

out = []
for dist in sys.argv[1:]:
    try:
        p = md.distribution(dist).locate_file("cmeel.prefix")
    except md.PackageNotFoundError:
        sys.exit(f"safe_traj build: the wheel {dist!r} is not installed in the build environment")
    p = str(p)
    if p not in out:
        out.append(p)
print(";".join(out), end="")
