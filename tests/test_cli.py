import importlib.util
import subprocess
import sys

import numpy as np
import pytest

import tessera
from tessera import post
from tessera import cli
from tessera.cli import main


def test_render_demo_png(tmp_path, capsys):
    out = tmp_path / "x.png"
    assert main(["render", "-o", str(out), "--width", "64", "--height", "48"]) == 0
    pixels = post.read_image(out)
    assert pixels.shape == (48, 64, 4)
    assert len(np.unique(pixels.reshape(-1, 4), axis=0)) > 10
    printed = capsys.readouterr().out
    assert "Tessera render report" in printed
    assert str(out) in printed and "64x48" in printed


def test_module_runs_as_a_program(tmp_path):
    out = tmp_path / "y.png"
    done = subprocess.run([sys.executable, "-m", "tessera", "render", "-o", str(out),
                           "--width", "32", "--height", "24"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert post.read_image(out).shape == (24, 32, 4)


def test_bad_setting_is_a_one_line_error(tmp_path, capsys):
    assert main(["render", "-o", str(tmp_path / "x.png"), "--width", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tessera: error: ") and "width" in err
    assert "Traceback" not in err
    assert not (tmp_path / "x.png").exists()


def test_bad_setting_in_a_subprocess_has_no_traceback(tmp_path):
    done = subprocess.run([sys.executable, "-m", "tessera", "render", "-o", str(tmp_path / "x.png"),
                           "--width", "0"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "tessera: error:" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.parametrize("argv", [["render", "--shading", "SMOOTH"], ["render", "--width", "wide"],
                                  ["render", "--passes", "depth,nrm"], ["render", "--aa-samples", "3"], []])
def test_usage_errors_exit_2(argv, capsys):
    assert main(argv) == 2
    assert "error:" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["render", "-o", "x.png", "shot.blend"], ["compare", "shot.blend"]])
def test_blend_files_need_bpy(argv, tmp_path, monkeypatch, capsys):
    """Without bpy in this interpreter: a clear one-line error, and nothing is started."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "shot.blend").write_bytes(b"BLENDER")
    monkeypatch.setattr(cli, "_find", lambda name: False)
    monkeypatch.setattr(cli.subprocess, "run", lambda *a, **k: pytest.fail("no child process without bpy"))
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "needs Blender as a Python module (pip install bpy==5.3.0" in err and "Traceback" not in err


def test_blend_files_run_the_addon_in_a_child_process(tmp_path, monkeypatch):
    """The core never imports bpy: it runs python -m tessera_tools.<module>, passing options through."""
    calls = []
    monkeypatch.setattr(cli, "_find", lambda name: True)
    monkeypatch.setattr(cli.subprocess, "run",
                        lambda argv, **k: calls.append(argv) or subprocess.CompletedProcess(argv, 3))
    assert main(["render", "-o", "o.png", "--frame", "4", "--lighting", "UNLIT", "a.blend"]) == 3
    assert main(["compare", "b.blend", "--eevee", "--width", "32"]) == 3
    assert calls == [
        [sys.executable, "-m", "tessera_tools.render_blend", "-o", "o.png", "--frame", "4",
         "--lighting", "UNLIT", "--", "a.blend"],
        [sys.executable, "-m", "tessera_tools.compare", "-o", "compare.png", "--eevee", "--width", "32",
         "--", "b.blend"]]


def test_the_command_line_never_imports_bpy():
    code = ("import sys, tessera, tessera.cli; tessera.cli.build_parser().parse_args(['compare', 'x.blend']); "
            "print('bpy' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"


def test_other_scene_files_are_refused(tmp_path, capsys):
    assert main(["render", "-o", str(tmp_path / "x.png"), str(tmp_path / "scene.obj")]) == 2
    assert "unsupported scene file" in capsys.readouterr().err
    assert main(["compare", str(tmp_path / "scene.obj")]) == 2
    assert "not a .blend" in capsys.readouterr().err


def test_unwritable_output_fails_before_rendering(tmp_path, capsys):
    assert main(["render", "-o", str(tmp_path / "missing" / "x.png"), "--width", "8", "--height", "8"]) == 2
    captured = capsys.readouterr()
    assert "does not exist" in captured.err
    assert "Tessera render report" not in captured.out
    assert main(["render", "-o", str(tmp_path / "x.gif")]) == 2
    assert "unsupported extension" in capsys.readouterr().err


def test_exr_output(tmp_path, capsys):
    out = tmp_path / "x.exr"
    assert main(["render", "-o", str(out), "--width", "40", "--height", "30", "--aa", "MSAA"]) == 0
    assert post.channel_names(out) == ("R", "G", "B", "A")
    assert post.read_image(out).shape == (30, 40, 4)


def test_depth_pass_in_exr(tmp_path, capsys):
    out = tmp_path / "x.exr"
    assert main(["render", "-o", str(out), "--width", "40", "--height", "30", "--passes", "depth"]) == 0
    names = post.channel_names(out)
    assert names == ("R", "G", "B", "A", "Z")
    z = post.read_image(out)[..., names.index("Z")]
    assert np.isinf(z).any() and (z[np.isfinite(z)] > 0).all()


def test_passes_need_exr(tmp_path, capsys):
    assert main(["render", "-o", str(tmp_path / "x.png"), "--passes", "depth"]) == 2
    assert ".exr" in capsys.readouterr().err


def test_options_reach_the_renderer(tmp_path, capsys):
    argv = ["render", "-o", str(tmp_path / "x.png"), "--width", "32", "--height", "24", "--lighting", "UNLIT",
            "--shading", "FLAT", "--aa-samples", "4", "--texture-filter", "NEAREST", "--threads", "1",
            "--backface-culling", "--no-skip-unused"]
    assert main(argv) == 0
    report = capsys.readouterr().out
    assert "UNLIT" in report and "4 sample(s)/pixel" in report and "1 threads" in report


def test_version_and_help(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"tessera {tessera.__version__}"
    assert main(["--help"]) == 0
    assert "render" in capsys.readouterr().out


def test_report_arguments_pass_through_to_the_blender_side(monkeypatch):
    from tessera import cli
    seen = []
    monkeypatch.setattr(cli, "run_blender_command", lambda command, argv: seen.append((command, argv)) or 0)
    assert cli.main(["report", "--runs", "1", "--scenes", "thin_wires", "--help"]) == 0
    assert seen == [("report", ["--runs", "1", "--scenes", "thin_wires", "--help"])]
    assert "report" in cli.build_parser().format_help()


def test_each_blender_side_command_is_found_by_name_and_a_missing_one_is_a_clear_error():
    from tessera import cli
    for command in ("compare", "report", "render-blend", "render-frames", "farm"):
        module = cli.blender_command_module(command)
        assert importlib.util.find_spec(module) is not None, (command, module)
    with pytest.raises(ValueError, match="'bake' is not available; install them from the checkout"):
        cli.blender_command_module("bake")


class Exec(Exception):
    """What the fake os.execv raises: the process would have become ``argv``."""


def test_frames_of_a_blend_become_the_farm_as_given_and_one_sample_goes_to_render_frames(monkeypatch):
    calls = []
    monkeypatch.setattr(cli, "_find", lambda name: True)
    monkeypatch.setattr(cli.subprocess, "run",
                        lambda argv, **k: calls.append(argv) or subprocess.CompletedProcess(argv, 0))

    def execv(path, argv):
        raise Exec(path, argv)

    monkeypatch.setattr(cli.os, "execv", execv)
    frames = ["render", "a.blend", "--passes", "depth,instance", "--frames", "1-24", "--passes-only",
              "--slurm-jobs", "3", "--slurm-cpus", "4", "-o", "out/frame_####.exr"]
    with pytest.raises(Exec) as became:
        main(frames)
    assert became.value.args == (sys.executable, [sys.executable, "-m", "tessera_farm", *frames[1:]])
    with pytest.raises(Exec) as became:
        main(["render", "a.blend", "--frames", "1-24", "-o", "out/f_####.png"])
    assert became.value.args[1] == [sys.executable, "-m", "tessera_farm", "a.blend", "--frames", "1-24",
                                    "-o", "out/f_####.png"]
    assert main(["render", "a.blend", "--passes", "depth", "--frame", "3", "-o", "one.exr"]) == 0
    assert calls == [[sys.executable, "-m", "tessera_tools.render_frames", "-o", "one.exr", "--passes", "depth",
                      "--frame", "3", "--", "a.blend"]]


@pytest.mark.parametrize("argv,message", [
    (["render", "a.blend", "--passes-only", "-o", "f.exr"], "name the passes too"),
    (["render", "--frames", "1-3", "-o", "f.exr"], "only for a .blend"),
    (["render", "--workers", "2", "-o", "f.png"], "only for --frames of a .blend"),
    (["render", "a.blend", "--workers", "2", "-o", "f.png"], "only with --frames"),
    (["render", "a.blend", "--frames", "1-3"], "give the output pattern"),
    (["render", "a.blend", "--frames", "1-3", "--backface-culling", "-o", "f_#.png"], "not available for a .blend"),
])
def test_frames_and_passes_only_without_what_they_need_are_refused(argv, message, monkeypatch, capsys):
    monkeypatch.setattr(cli, "_find", lambda name: True)
    monkeypatch.setattr(cli.subprocess, "run", lambda *a, **k: pytest.fail("nothing is started"))
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_an_unknown_option_is_refused_unless_it_goes_to_the_farm(monkeypatch, capsys):
    monkeypatch.setattr(cli, "_find", lambda name: True)
    monkeypatch.setattr(cli.subprocess, "run", lambda *a, **k: pytest.fail("nothing is started"))
    assert main(["render", "a.blend", "--slurm-cpus", "4", "-o", "x.png"]) == 2
    assert "unrecognized arguments: --slurm-cpus" in capsys.readouterr().err


def test_passes_only_demo_reports_what_it_left_out(tmp_path, capsys):
    out = tmp_path / "x.exr"
    assert main(["render", "-o", str(out), "--width", "40", "--height", "30", "--passes", "depth,mesh",
                 "--passes-only"]) == 0
    report = capsys.readouterr().out
    assert "passes only" in report and "data passes depth, mesh" in report
    assert [line.split()[1] for line in report.splitlines() if line.split()[:1] == ["lighting"]] == ["skipped"]
    assert {"Z", "mesh"} <= set(post.channel_names(out))
