"""The command line as a whole: --version, global flags anywhere, one short-flag scheme, examples
in every verb's help, --json meaning JSON only, and journal-ready log lines under systemd."""
import argparse
import io
import json
import logging

import pytest

from appliance import cli
from appliance.cli import COMMANDS, SHORT_FLAGS, JournalFormatter, build_parser, configure_logging, main
from molt_core import __version__


def _verbs(parser, prefix=()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield prefix + (name,), child
                yield from _verbs(child, prefix + (name,))


def test_version(capsys):
    with pytest.raises(SystemExit) as end:
        main(["--version"])
    assert end.value.code == 0 and capsys.readouterr().out.strip() == f"molt {__version__}"
    with pytest.raises(SystemExit):
        main(["track", "-V"])
    assert capsys.readouterr().out.strip() == f"molt {__version__}"


def test_global_flags_anywhere(tmp_path, capsys):
    cfg = tmp_path / "molt.toml"
    cfg.write_text('[game]\nmodality = "carom"\n')
    for argv in (["-v", "config", "check", str(cfg)], ["config", "-v", "check", str(cfg)],
                 ["config", "check", str(cfg), "-v"]):
        logging.getLogger().setLevel(logging.INFO)
        assert main(argv) == 0, argv
        assert logging.getLogger().level == logging.DEBUG, argv
    assert main(["config", "check", str(cfg), "-q"]) == 0
    assert logging.getLogger().level == logging.WARNING
    logging.getLogger().setLevel(logging.WARNING)
    capsys.readouterr()


def test_one_short_flag_scheme_and_examples_everywhere():
    parser = build_parser()
    verbs = list(_verbs(parser))
    assert {v[0] for v, _ in verbs} == set(COMMANDS)
    for path, p in verbs:
        longs = {}
        for action in p._actions:
            shorts = [o for o in action.option_strings if len(o) == 2]
            long = [o for o in action.option_strings if o.startswith("--")]
            for s in shorts:
                assert s in SHORT_FLAGS, f"molt {' '.join(path)}: {s} is not in the scheme"
                assert SHORT_FLAGS[s] in long, f"molt {' '.join(path)}: {s} means {long}, not {SHORT_FLAGS[s]}"
            for o in long:
                longs[o] = shorts
        for short, long in SHORT_FLAGS.items():
            if long in longs:
                assert short in longs[long], f"molt {' '.join(path)}: {long} lacks its short flag {short}"
        if len(path) == 1 and not p.get_default("_import_error"):
            assert "examples:" in (p.epilog or ""), path
            shown = [ln.strip() for ln in p.epilog.splitlines()[1:] if ln.strip()]
            assert shown and all(ln.startswith(f"molt {path[0]}") for ln in shown), (path, shown)
            for ln in shown:  # every example parses
                words = [w.strip("'") for w in ln.split()[1:]]
                parser.parse_args(words)


def test_bench_json_is_json_only(tmp_path, capsys, monkeypatch):
    import appliance.bench.speed as speed
    # the measurement stubbed with its result's shape: this test is about what reaches stdout
    figures = {"core_fps": {"snooker": 123.0}, "paper_faithful_core_fps": {"snooker": 61.0},
               "speedup": {"snooker": 2.0}, "frame_fps": {"snooker": 100.0}}
    monkeypatch.setattr(speed, "run_speed", lambda quick=False: dict(figures, clip={"snooker": "synth"}))
    out = tmp_path / "bench.json"
    assert main(["bench", "--sections", "speed", "-j", "-o", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert json.loads(stdout) == figures
    assert stdout.count("\n") == 1
    assert out.with_suffix(".txt").read_text().strip()  # the table is still kept beside the results
    assert main(["bench", "--sections", "speed", "-o", str(out)]) == 0
    assert "results:" in capsys.readouterr().out  # without -j: the table


def test_journal_lines_have_a_priority_and_no_timestamp(monkeypatch):
    monkeypatch.setenv("JOURNAL_STREAM", "8:12345")
    stream = io.StringIO()
    handler = configure_logging(stream=stream)
    try:
        log = logging.getLogger("molt.test")
        log.warning("camera lost")
        log.info("shot stored")
        log.error("two\nlines")
        log.debug("hidden at info")
    finally:
        logging.getLogger().removeHandler(handler)
    assert stream.getvalue().splitlines() == ["<4>molt.test: camera lost", "<6>molt.test: shot stored",
                                              "<3>molt.test: two", "<3>lines"]
    assert isinstance(handler.formatter, JournalFormatter)
    monkeypatch.delenv("JOURNAL_STREAM")
    plain = io.StringIO()
    handler = configure_logging(stream=plain)
    try:
        logging.getLogger("molt.test").warning("x")
    finally:
        logging.getLogger().removeHandler(handler)
    assert plain.getvalue().endswith(" WARNING molt.test: x\n") and plain.getvalue()[:4].isdigit()
    assert cli.PRIORITY[logging.WARNING] == 4
