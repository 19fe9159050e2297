"""Typed command-line values of the benchmark scripts: a bad one is argparse's one-line error and
exit 2 before anything is measured (a benchmark that fails after an hour of rounds measures nothing)."""
import argparse
import re


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, not {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, not {text!r}")
    return value


def frame_index(text: str) -> int:
    """A frame index: a whole number >= 0."""
    if not re.fullmatch(r"[0-9]+", text.strip()):
        raise argparse.ArgumentTypeError(f"expected a frame index (a whole number >= 0), not {text!r}")
    return int(text)


def int_list(text: str) -> list[int]:
    """'160,320' -> [160, 320], each >= 1."""
    return [positive_int(t) for t in text.split(",")]


def map_name(text: str) -> str:
    from ledsim.scenes import MAP_NAMES

    if text not in MAP_NAMES:
        raise argparse.ArgumentTypeError(f"unknown map {text!r} (maps: {', '.join(MAP_NAMES)})")
    return text


def illumination(text: str) -> str:
    """One illumination spec that ledsim parses ('hb', 'checker1.0', ...)."""
    from ledsim.errors import LedsimError
    from ledsim.headlight import parse_illumination

    try:
        parse_illumination(text)
    except LedsimError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def illuminations(text: str) -> list[str]:
    """'hb,checker1.0' -> the specs, each one ledsim parses."""
    return [illumination(spec) for spec in text.split(",")]


def frame_selection(text: str) -> str:
    """A count ('8': frames 0..7) or two or more frame indices 'i,j,...', optionally '+warm'; as given."""
    if not re.fullmatch(r"[0-9]+|[0-9]+(,[0-9]+)+(\+warm)?", text) or text == "0":
        raise argparse.ArgumentTypeError(f"expected a count >= 1 or frames 'i,j,...' (+warm), not {text!r}")
    return text


def results_name(text: str) -> str:
    """A file name in benchmarks/results/ (no folder, ending .json)."""
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*\.json", text):
        raise argparse.ArgumentTypeError(f"expected a file name like setup_demo_uv.json, not {text!r}")
    return text
