"""recorder: what `mapf up` writes, for runs it did not start (compose, several hosts)."""

from __future__ import annotations

import time

from mapf.commands.monitor import Monitor
from mapf.commands.targets import RunAverage, run_fraction
from mapf.learn.runner import net_spec
from mapf.rundir import RunDir
from services.common import Shell
from services.recorder.settings import RecorderSettings

LOG_EVERY = 10  # episodes between progress lines in the log


def run(settings: RecorderSettings, shell: Shell) -> int:
    """metrics.jsonl/TensorBoard from episode results, target.pt from every θ⁻ broadcast,
    average.pt (θ̄) from the broadcasts after `target_average_from` of the preset's episodes."""
    cfg = settings.train_config()
    run_dir = RunDir(settings.run_dir, cfg, extra={
        "runner": "recorder", "run": settings.run, "team": settings.team,
        "preset": settings.preset, "preset_overrides": settings.preset_overrides,
    })
    monitor = Monitor(shell.session, shell.keys, settings.team, run_dir, cfg)
    # A recorder restarted on a running team continues its θ̄ (a new team restarts it).
    average = RunAverage(cfg, run_dir.path, net_spec(cfg), resume=True)
    shell.on_close(monitor)
    shell.add_gauges(lambda: {"episodes_logged": monitor.episodes,
                              "target_version": monitor.target_version})
    shell.ready()
    monitor.fetch_target()  # θ⁻ at once: target.pt exists as soon as the averager is up
    next_fetch = time.monotonic() + settings.target_every_s
    try:
        while not shell.stopping:
            shell.wait(0.5)
            shell.poll_ctl()
            monitor.alive_ids()  # starts the rate clock once an env worker is up
            for rec in monitor.poll():
                if rec["episode"] % LOG_EVERY == 0:
                    shell.log.info("episode %d, env step %d, completion %.3f, θ⁻ v%d",
                                   rec["episode"], rec["env_steps"], rec["completion"],
                                   monitor.target_version)
            if time.monotonic() >= next_fetch:  # a lost broadcast is made up for here
                monitor.fetch_target()
                next_fetch = time.monotonic() + settings.target_every_s
            # No time budget here: how far the run is counts the preset's episodes.
            monitor.offer_target(average, run_fraction(0.0, None, monitor.episodes, cfg.episodes))
        monitor.poll()
        monitor.write_counters(run_dir.path / "counters.json", exit_codes={})
    finally:
        run_dir.close()
    return 0
