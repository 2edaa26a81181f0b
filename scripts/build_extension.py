# SPDX-License-Identifier: GPL-3.0-or-later
"""Build per-platform ContactEdit extension zips with bundled wheels.

Downloads the wheels in requirements-ext.txt for every (Python, platform)
pair with ``pip download --only-binary=:all:``, stages the extension with a
generated manifest (wheels + platforms), then runs the ``blender_ext.py``
shipped in the bpy wheel: ``build --split-platforms`` and ``validate``.

    python scripts/build_extension.py [--pythons 311 313] [--platforms linux-x64 ...]
"""
import argparse
import pathlib
import re
import shutil
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
PLATFORM_TAGS = {
    "linux-x64": ["manylinux_2_17_x86_64", "manylinux2014_x86_64", "manylinux_2_28_x86_64",
                  "manylinux_2_27_x86_64", "manylinux1_x86_64", "manylinux2010_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_11_0_arm64", "macosx_12_0_arm64", "macosx_13_0_arm64",
                    "macosx_14_0_arm64", "macosx_10_15_universal2", "macosx_11_0_universal2"],
}
EXCLUDE = {".git", ".venv", ".ci", "dist", "build", "out", "tests", "bench", "docs", "scripts", "batch",
           ".cache", "__pycache__", ".pytest_cache", "Makefile"}


def blender_ext():
    import importlib.util
    spec = importlib.util.find_spec("bpy")       # locate the wheel without importing Blender
    bases = list(spec.submodule_search_locations or []) if spec else []
    found = sorted(f for b in bases for f in pathlib.Path(b).glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        sys.exit("blender_ext.py not found in the bpy wheel")
    return found[-1]


def requirements():
    out = []
    for line in (ROOT / "requirements-ext.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            out.append(line)
    return out


def download(req, py, platform, dest):
    """Download one wheel; return its path, or None if none is published."""
    cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:",
           "--python-version", py, "--implementation", "cp", "-d", str(dest), req]
    for tag in PLATFORM_TAGS[platform]:
        cmd += ["--platform", tag]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        return None
    # pip names the file it saved or found already downloaded
    for line in r.stdout.splitlines():
        m = re.search(r"(?:Saved|File was already downloaded)\s+(\S+\.whl)", line)
        if m:
            return (dest / pathlib.Path(m.group(1)).name).resolve()
    return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pythons", nargs="+", default=["311", "313"], help="CPython versions, e.g. 311 313")
    ap.add_argument("--platforms", nargs="+", default=list(PLATFORM_TAGS), choices=list(PLATFORM_TAGS))
    ap.add_argument("--out", default=str(ROOT / "dist"))
    ap.add_argument("--cache", default=str(ROOT / ".cache" / "wheels"))
    args = ap.parse_args(argv)
    cache = pathlib.Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    import tempfile
    try:
        import fcntl
    except ImportError:                  # Windows: no lock (one build at a time there)
        fcntl = None
    (ROOT / "build").mkdir(exist_ok=True)
    # a stage of its own and the wheel cache locked: builds may run side by side (pytest -n 2)
    stage = pathlib.Path(tempfile.mkdtemp(prefix="stage_", dir=ROOT / "build")) / "contact_edit"
    with open(cache / ".lock", "w") as lock:
        if fcntl is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            return _build(args, cache, stage)
        finally:
            shutil.rmtree(stage.parent, ignore_errors=True)


def _build(args, cache, stage):
    shutil.copytree(ROOT, stage, ignore=lambda d, names: [n for n in names if n in EXCLUDE or n.endswith(".pyc")
                                                          or n.endswith(".blend1")])
    (stage / "wheels").mkdir()
    wheels, platforms = set(), []
    for plat in args.platforms:
        missing, got = [], []
        for py in args.pythons:
            pyv = f"{py[0]}.{py[1:]}"
            for req in requirements():
                w = download(req, pyv, plat, cache)
                if w is None:
                    missing.append(f"{req} (cp{py})")
                else:
                    got.append(w)
        if missing:
            print(f"skip {plat}: no wheel for {', '.join(missing)}")
            continue
        platforms.append(plat)
        for w in got:
            shutil.copy2(w, stage / "wheels" / w.name)
            wheels.add(w.name)
    if not platforms:
        sys.exit("no platform has every wheel")
    manifest = (stage / "blender_manifest.toml").read_text()
    lines = "\n".join(f'  "./wheels/{w}",' for w in sorted(wheels))
    plats = ", ".join(f'"{p}"' for p in platforms)
    manifest = manifest.replace("[build]", f"platforms = [{plats}]\nwheels = [\n{lines}\n]\n\n[build]")
    (stage / "blender_manifest.toml").write_text(manifest)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tool = blender_ext()
    subprocess.run([sys.executable, str(tool), "build", "--source-dir", str(stage), "--output-dir", str(out),
                    "--split-platforms"], check=True)
    zips = sorted(out.glob("contact_edit-*.zip"))
    for z in zips:
        subprocess.run([sys.executable, str(tool), "validate", str(z)], check=True)
        print(f"built and validated {z.relative_to(ROOT) if z.is_relative_to(ROOT) else z}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
