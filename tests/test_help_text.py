"""Help text: every option of the user-facing subcommands explains itself, once, in plain text."""
import argparse
import contextlib
import io

import pytest

from ledsim.cli import build_parser


def subparser(parser: argparse.ArgumentParser, *names: str) -> argparse.ArgumentParser:
    for name in names:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[name]
    return parser


@pytest.mark.parametrize("path", [("scene", "generate"), ("scene", "annotate"), ("dataset", "export"),
                                  ("dataset", "preview"), ("render",)])
def test_every_option_has_help(path):
    parser = subparser(build_parser(), *path)
    missing = [a.dest for a in parser._actions if not a.help and not isinstance(a, argparse._SubParsersAction)]
    assert not missing, f"{' '.join(path)}: no help for {missing}"


def test_scene_help_has_no_rest_markup():
    text = subparser(build_parser(), "scene").format_help()
    assert "``" not in text and "ledsim scene list|generate|annotate" in text


def test_led_depth_help_lists_every_subcommand_and_no_empty_defaults():
    from led_depth.cli import build_parser as ld_parser

    parser = ld_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    top = parser.format_help()
    description = top.split("positional arguments")[0]
    assert all(name in description for name in sub.choices), (list(sub.choices), description)
    for name, p in sub.choices.items():
        text = p.format_help()
        assert "(default: None)" not in text and "(default: [])" not in text, name
    out_help = subparser(parser, "reproduce").format_help().split("--out DIR")[-1].split("--quiet")[0]
    assert out_help.count("default") == 1, out_help
    assert "(default: 70)" in subparser(parser, "train").format_help()   # real defaults still shown


def test_readme_states_the_demo_command_the_makefile_runs():
    import re
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    args = re.search(r"^DEMO_ARGS \?= (.+)$", (repo / "Makefile").read_text(), re.M).group(1).strip()
    assert f"ledsim render scenes/demo_street.xml {args} --out out/demo --overwrite" in (repo / "README.md").read_text()


def _ld_parser():
    from led_depth.cli import build_parser as ld_parser

    return ld_parser()


# every command with a quiet flag, with what it needs besides
QUIET_COMMANDS = [("ledsim", ["render", "s.xml", "--out", "o"]), ("ledsim", ["dataset", "generate", "c.toml", "--out", "o"]),
                  ("led-depth", ["train", "ROOT"]), ("led-depth", ["eval", "best.pt", "ROOT"]),
                  ("led-depth", ["sweep", "domain", "ROOT"]), ("led-depth", ["reproduce", "c.toml"]),
                  ("led-depth", ["learn-pattern", "c.toml"])]


@pytest.mark.parametrize("prog,argv", QUIET_COMMANDS)
def test_quiet_is_one_flag_with_one_name_first_everywhere(prog, argv):
    """--quiet, -q and ledsim's old --no-progress set the same flag in ledsim and led-depth;
    --help names --quiet first and says the other is the same."""
    parser = build_parser() if prog == "ledsim" else _ld_parser()
    for flag in ("--quiet", "-q", "--no-progress"):
        assert parser.parse_args(argv + [flag]).quiet is True, flag
    assert parser.parse_args(argv).quiet is False
    action = next(a for a in subparser(parser, *argv[:2 if argv[0] == "dataset" else 1])._actions if a.dest == "quiet")
    assert action.option_strings == ["--quiet", "-q", "--no-progress"]
    assert "--no-progress is the same flag" in action.help


def test_photometry_is_lamp_equals_file_in_render_and_headlight(tmp_path):
    """Both commands take LAMP=FILE; a bare FILE only where one lamp is meant (headlight: the HD
    module), and the other cases are one line, exit 2."""
    from ledsim.cli import main
    from ledsim.cli_base import lamp_file
    from ledsim.headlight import cli as hcli
    from ledsim_testing import PHOTOMETRY, SCENES

    assert lamp_file("hd_module=a.ies") == ("hd_module", "a.ies")
    assert lamp_file("a.ies") == (None, "a.ies") and lamp_file("./x=y.ies") == (None, "./x=y.ies")
    for bad in ("low_beam_left=", ""):
        with pytest.raises(argparse.ArgumentTypeError):
            lamp_file(bad)
    for name in ("render", "headlight show"):
        p = subparser(build_parser(), *name.split())
        assert next(a for a in p._actions if a.dest == "photometry").metavar == "LAMP=FILE", name

    beam = str(PHOTOMETRY / "high_beam_r112.ies")
    peaks = {}
    for value in (None, beam, f"hd_module={beam}"):
        args = build_parser().parse_args(["headlight", "info"] + (["--photometry", value] if value else []))
        peaks[value] = hcli.build(args).base.peak_cd
    assert peaks[beam] == peaks[f"hd_module={beam}"] != peaks[None]   # the option is the module's file

    for argv in (["headlight", "info", "--photometry", f"low_beam_left={beam}"],
                 ["render", str(SCENES / "wall.xml"), "--photometry", beam, "--out", str(tmp_path / "o")]):
        buf = io.StringIO()
        with contextlib.redirect_stderr(buf):
            assert main(argv) == 2
        lines = buf.getvalue().strip().splitlines()
        assert len(lines) == 1 and ("LAMP=FILE" in lines[0] or "hd_module=FILE or FILE" in lines[0]), lines
    assert not (tmp_path / "o").exists()


def test_illumination_metavars_say_what_each_takes():
    """A spec where an illumination is rendered or drawn, a folder where a dataset's is read."""
    def metavar(parser, path, dest):
        return next(a for a in subparser(parser, *path)._actions if a.dest == dest).metavar

    assert metavar(build_parser(), ["render"], "patterns") == "SPEC"
    assert metavar(build_parser(), ["headlight", "show"], "pattern") == "SPEC"
    assert metavar(build_parser(), ["headlight", "check"], "pattern_spec") == "SPEC"
    assert metavar(build_parser(), ["dataset", "export"], "illumination") == "FOLDER"
    ld = _ld_parser()
    assert metavar(ld, ["train"], "train_illumination") == metavar(ld, ["train"], "val_illumination") == "FOLDER"
    assert metavar(ld, ["eval"], "illumination") == "FOLDER"
    assert metavar(ld, ["sweep"], "illuminations") == "FOLDER,FOLDER"
