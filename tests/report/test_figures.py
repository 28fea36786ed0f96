"""The figures: drawn without touching the user's matplotlib state."""

import subprocess
import sys
import textwrap


def test_figures_leave_the_users_backend_and_open_figures_alone(tmp_path):
    """A notebook user's backend stays theirs after importing and drawing pmarm's figures,
    and pmarm's figures are not left in pyplot's list of open figures."""
    code = textwrap.dedent(f"""
        import matplotlib
        matplotlib.use("svg")
        import matplotlib.pyplot as plt
        from pmarm import Scenario, run_trials
        from pmarm.report.figures import write_all
        ds = run_trials(Scenario.paper().replace(T=0.6, trials=1), "ilbc")
        paths = write_all({{"ilbc": ds}}, {str(tmp_path)!r}, jobs=1)
        assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
        assert plt.get_fignums() == [], plt.get_fignums()
        print(len(paths))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.strip()) >= 7
    assert (tmp_path / "fig13_errors.png").stat().st_size > 10_000
