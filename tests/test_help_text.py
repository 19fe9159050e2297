"""Help text: every option of the user-facing subcommands explains itself, once, in plain text."""
import argparse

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
