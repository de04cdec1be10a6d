"""The shipped cases, meshes and study data are package data: an installed hybrid finds them
from any folder."""
import os
import subprocess
import sys

from conftest import CASES, ROOT


def _clean_copy(dest):
    """The files git tracks, copied to ``dest`` (as a clean clone has them: no egg-info,
    whose file list would add package data that setup.py does not name)."""
    import shutil

    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.splitlines()
    for f in files:
        (dest / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dest / f)
    return dest


def test_built_package_carries_cases_and_meshes(tmp_path):
    lib = tmp_path / "lib"
    src = _clean_copy(tmp_path / "src")
    subprocess.run([sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(lib)],
                   cwd=src, check=True, capture_output=True)
    shipped = sorted(p.name for p in CASES.glob("*.toml"))
    assert sorted(p.name for p in (lib / "hybrid" / "cases").glob("*.toml")) == shipped
    meshes = sorted(p.name for p in (ROOT / "meshes").glob("*.msh"))
    assert meshes and sorted(p.name for p in (lib / "hybrid" / "meshes").glob("*.msh")) == meshes
    data = sorted(p.name for p in (ROOT / "hybrid" / "studies" / "data").iterdir() if p.is_file())
    assert data and sorted(p.name for p in (lib / "hybrid" / "studies" / "data").iterdir()) == data
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(lib)}
    out = subprocess.run([sys.executable, "-m", "hybrid.cli", "cases"], cwd=elsewhere, env=env,
                         capture_output=True, text=True, check=True).stdout
    assert sorted(ln.split()[0] + ".toml" for ln in out.splitlines()) == shipped
    code = ("from hybrid.io.cases import find_case; from hybrid.io.case import load_case, "
            "case_path; c = load_case(find_case('sod_fv_2d')); "
            "print(find_case('sod_fv_2d')); print(case_path(c, c['mesh']['file']).resolve())")
    case, mesh = subprocess.run([sys.executable, "-c", code], cwd=elsewhere, env=env,
                                capture_output=True, text=True, check=True).stdout.split()
    assert case.startswith(str(lib)) and mesh.startswith(str(lib)) and os.path.isfile(mesh)
