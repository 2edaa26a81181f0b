# SPDX-License-Identifier: GPL-3.0-or-later
"""The command-line framework (operators/cli/app.py): the envelope, the exit
codes, the one-line errors, --save refused without success, stdout markers.
The sub-commands themselves are tested in test_cli*.py."""
import json

import pytest

pytest.importorskip("bpy")


@pytest.fixture(scope="module")
def cli(registered):
    from contact_edit_ext.operators.cli import app
    calls = []

    def run(args):
        import bpy
        calls.append(args.n)
        if args.n < 0:
            from contact_edit_ext.contact_edit.errors import ContactEditError
            raise ContactEditError("n must not be negative\n(second line)")
        if args.n == 7:
            bpy.context.scene.collection.objects.link(bpy.data.objects.new("CLI_probe", None))
        return app.Outcome({"n": args.n}, code=app.EXIT["regression"] if args.n == 1 else 0)

    app.command("probe", "test probe", arguments=lambda p: p.add_argument("--n", type=int, default=0),
                writes=True)(run)
    yield app, calls
    app.COMMANDS.pop("probe", None)


def test_envelope_to_file_and_stdout(cli, tmp_path, capsys):
    app, _ = cli
    out = tmp_path / "sub" / "r.json"
    assert app.main(["probe", "--n", "3", "--out", str(out)]) == 0
    env = json.loads(out.read_text())
    assert env == {"schema": app.SCHEMA, "command": "probe", "ok": True, "exit_code": 0,
                   "file": env["file"], "saved": None, "result": {"n": 3}}
    capsys.readouterr()
    assert app.main(["probe", "--n", "4"]) == 0
    assert app.parse_stdout(capsys.readouterr().out)["result"] == {"n": 4}


def test_exit_codes_and_one_line_errors(cli, tmp_path, capsys):
    app, _ = cli
    capsys.readouterr()
    assert app.main(["probe", "--n", "x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("contact_edit probe: error: argument --n")
    assert app.main(["nope"]) == 2
    assert app.main([]) == 2
    capsys.readouterr()
    out = tmp_path / "fail.json"
    assert app.main(["probe", "--n", "-1", "--out", str(out)]) == 3
    assert capsys.readouterr().err.strip() == "contact_edit probe: error: n must not be negative (second line)"
    env = json.loads(out.read_text())
    assert env["ok"] is False and env["exit_code"] == 3 and "negative" in env["error"]
    assert app.main(["probe", "--n", "1"]) == 1                     # a regression outcome
    assert app.main(["probe", str(tmp_path / "missing.blend")]) == 2
    (tmp_path / "x.txt").write_text("x")
    assert app.main(["probe", str(tmp_path / "x.txt")]) == 2
    assert app.main(["--help"]) == 0 and "probe" in capsys.readouterr().out


def test_save_only_after_success(cli, tmp_path):
    import bpy
    app, _ = cli
    blend = tmp_path / "s.blend"
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    before = blend.stat().st_mtime_ns
    assert app.main(["probe", str(blend), "--n", "1", "--save"]) == 2          # a failed check is not saved
    assert app.main(["probe", str(blend), "--n", "-1", "--save"]) == 3
    assert blend.stat().st_mtime_ns == before
    copy = tmp_path / "copy.blend"
    assert app.main(["probe", str(blend), "--n", "7", "--save-as", str(copy), "--out", str(tmp_path / "o.json")]) == 0
    assert json.loads((tmp_path / "o.json").read_text())["saved"] == str(copy)
    assert blend.stat().st_mtime_ns == before
    bpy.ops.wm.open_mainfile(filepath=str(copy))
    assert "CLI_probe" in bpy.data.objects
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert app.main(["probe", "--n", "2", "--save"]) == 2                    # never saved: no path
