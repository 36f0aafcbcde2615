"""Every command's --help prints and exits 0 (argparse formats help strings with %-expansion: a bare
'%' in one crashes only --help, never a normal run)."""

from __future__ import annotations

import pytest

from safe_traj.cli import BENCH_TARGETS, COMMANDS, main


@pytest.mark.parametrize("argv", [[c] for c in COMMANDS] + [["bench", t] for t in BENCH_TARGETS] + [[]])
def test_help_prints_and_exits_0(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "usage: safe-traj" in out and "--help" in out
