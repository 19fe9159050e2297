"""ledsim.cli_base: the error discipline `ledsim` and `led-depth` share."""
import os
import signal
import time

import pytest

from ledsim.cli_base import Parser, run_main
from ledsim.errors import LedsimError


def _parser(action):
    p = Parser(prog="tool")
    sub = p.add_subparsers(dest="command", parser_class=Parser)
    c = sub.add_parser("go")
    c.add_argument("--n", type=int, default=1)
    c.set_defaults(func=action)
    return p


def _run(action, capsys, argv=("go",), **kw):
    code = run_main(_parser(action), list(argv), "tool", **kw)
    return code, capsys.readouterr()


def _raise(exc):
    def action(args):
        raise exc
    return action


def test_success_returns_the_command_status(capsys):
    assert _run(lambda a: None, capsys)[0] == 0
    assert _run(lambda a: 3, capsys)[0] == 3


def test_user_error_is_one_line_with_its_exit_code(capsys):
    code, cap = _run(_raise(LedsimError("bad value", source="cfg.toml")), capsys)
    assert code == 2 and cap.err == "tool: error: cfg.toml: bad value\n"
    code, cap = _run(_raise(LedsimError("x")), capsys, error_text=lambda e: f"<{e}>")
    assert cap.err == "tool: error: <x>\n"


def test_missing_or_unreadable_file_is_one_line(tmp_path, capsys):
    missing = tmp_path / "none.txt"
    code, cap = _run(lambda a: open(missing).read(), capsys)
    assert code == 2 and cap.err == f"tool: error: {missing}: No such file or directory\n"
    code, cap = _run(lambda a: open(tmp_path).read(), capsys)
    assert code == 2 and cap.err.startswith(f"tool: error: {tmp_path}: ") and cap.err.count("\n") == 1


def test_ctrl_c_and_sigterm_exit_130(capsys):
    code, cap = _run(_raise(KeyboardInterrupt()), capsys)
    assert code == 130 and cap.err == "tool: interrupted\n"

    def killed(args):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)   # the handler raises before this ends
        return 0
    before = signal.getsignal(signal.SIGTERM)
    t0 = time.monotonic()
    code, cap = _run(killed, capsys)
    assert code == 130 and cap.err == "tool: interrupted\n" and time.monotonic() - t0 < 4
    assert signal.getsignal(signal.SIGTERM) is before   # the handler is put back


def test_argparse_errors_and_no_command_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        run_main(_parser(lambda a: 0), ["go", "--n", "x"], "tool")
    err = capsys.readouterr().err.splitlines()
    assert exc.value.code == 2 and err[0].startswith("usage: tool go") and err[1].startswith("tool go: error: ")
    code, cap = _run(lambda a: 0, capsys, argv=())
    assert code == 2 and cap.out.startswith("usage: tool")


def test_render_takes_illumination_and_its_old_name_pattern():
    from ledsim.cli import build_parser

    p = build_parser()
    a = p.parse_args(["render", "s.xml", "--out", "o", "--illumination", "checker0.5", "--pattern", "hb", "-p", "lb"])
    assert a.patterns == ["checker0.5", "hb", "lb"]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_an_error_raised_by_the_interrupt_exits_130(signum, capsys):
    """drjit wraps a KeyboardInterrupt raised inside a kernel call in a RuntimeError: after a
    signal, any exception leaving the command is the interrupt (exit 130), not a crash. The command
    starts as a CLI process started in a terminal does, with Python's own SIGINT handler, and leaves
    SIGINT as it found it: a suite started in the background by a non-interactive shell (`make test
    &` in a script) inherits SIGINT ignored, as POSIX shells start such commands, and an ignored
    SIGINT stays ignored (ledsim/signals.py), so the test cannot take the handler as given."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)

    def wrapped(args):
        try:
            os.kill(os.getpid(), signum)
            time.sleep(5)
        except KeyboardInterrupt as exc:
            raise RuntimeError("drjit.custom(): error") from exc
    try:
        code, cap = _run(wrapped, capsys)
        assert code == 130 and cap.err == "tool: interrupted\n"
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        with pytest.raises(RuntimeError):   # without a signal an error stays an error
            _run(_raise(RuntimeError("drjit.custom(): a real error")), capsys)
    finally:
        signal.signal(signal.SIGINT, previous)


def test_reproduce_stops_with_the_interrupted_dataset(tmp_path, monkeypatch):
    """led-depth reproduce: an interrupted dataset run is an interrupt (exit 130 by run_main), not
    an 'incomplete dataset' error."""
    import importlib

    from led_depth.reproduce import make_dataset

    config, generate = (importlib.import_module(f"ledsim.dataset.{m}") for m in ("config", "generate"))
    stopped = generate.Summary(str(tmp_path), total=3, done_before=1, interrupted=True)
    monkeypatch.setattr(config, "load_config", lambda path: None)
    monkeypatch.setattr(generate, "generate", lambda *a, **k: stopped)
    cfg = type("Cfg", (), {"dataset": "d.toml", "dataset_workers": 1})()
    with pytest.raises(KeyboardInterrupt):
        make_dataset(cfg, tmp_path, progress=False, log=print)
