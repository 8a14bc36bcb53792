"""The tiltlog command line: thin typer commands that parse options and call library code.

Heavy imports (numpy, pandas, mcap, serial) happen inside the commands that use them, so
`tiltlog --help` starts fast. Every TiltlogError becomes one sentence on stderr and exit code 1.
Ctrl-C and SIGTERM stop a command after it has finished what it must (the recording file, the
removal of a half-written output): one sentence, "Stopped by Ctrl-C; …", and exit code 130 or
143, as a shell reports a process those signals ended. (`tiltlog record` takes both as the end
of the recording: it finishes the file, prints its summary and exits 0.)
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from typing import Annotated

import typer
from typer.core import TyperGroup

from tiltlog.cli import signals
from tiltlog.errors import ConfigError, Stopped, Terminated, TiltlogError
from tiltlog.experiments import Experiment
from tiltlog.files import check_distinct_outputs
from tiltlog.outputs.figures.kinds import Kind  # no matplotlib: the --kind choices

# What a signal that stops a command says when the command has nothing more particular to say.
STOPPED = "the command did not finish, and no output file was left half-written."


class _Commands(TyperGroup):
    """The commands, with Ctrl-C and SIGTERM made a Stopped sentence: typer itself turns a
    KeyboardInterrupt into a silent exit (0.28) or "Aborted!" and exit 1 (0.15)."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except (KeyboardInterrupt, Terminated) as err:
            raise Stopped(Stopped.signal_of(err), STOPPED) from None


app = typer.Typer(
    name="tiltlog",
    cls=_Commands,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)
firmware_app = typer.Typer(help="Put the tiltlog firmware on a board.", no_args_is_help=True)
app.add_typer(firmware_app, name="firmware")


def _print_version(value: bool) -> None:
    if value:
        from tiltlog import __version__

        typer.echo(f"tiltlog {__version__}")
        raise typer.Exit()


@app.callback()
def _options(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_print_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """Record, replay and analyse MPU6050 tilt experiments (MicroPython on an RP2040)."""


# ---- record ----
@app.command()
def record(
    port: Annotated[
        str,
        typer.Option(
            "--port",
            "-p",
            help="Device path, 'auto' (the one RP2040 attached) or a pyserial "
            "URL: sim://SCENARIO?…, socket://HOST:PORT, loop://.",
        ),
    ],
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="MCAP file to write (default: a name with experiment, trial and start time).",
        ),
    ] = None,
    duration: Annotated[
        float | None, typer.Option(help="Stop after this many seconds (default: Ctrl-C).")
    ] = None,
    rate: Annotated[
        int | None, typer.Option(help="Ask the board for this sample rate, Hz.")
    ] = None,
    experiment: Annotated[
        Experiment | None,
        typer.Option(
            help="The study's experiment this recording is a trial of (default: for a sim:// "
            "port, the one its scenario reproduces; else free)."
        ),
    ] = None,
    trial: Annotated[int, typer.Option(help="Trial number, stored in the session metadata.")] = 1,
    note: Annotated[str, typer.Option(help="Free text stored with the session.")] = "",
    ref_angles: Annotated[
        str | None, typer.Option(help="Reference angles in degrees, e.g. 0,30,45,60.")
    ] = None,
    force: Annotated[bool, typer.Option(help="Overwrite an existing output file.")] = False,
    live: Annotated[
        bool | None,
        typer.Option("--live/--no-live", help="Live status display (default: on a terminal)."),
    ] = None,
    q: Annotated[
        str | None,
        typer.Option(
            "--q",
            help="Set the board's Kalman Q_angle before streaming: one value (tiltlog tune "
            "prints the line to use); a parameter not given keeps the board's.",
        ),
    ] = None,
    q_bias: Annotated[
        str | None, typer.Option("--q-bias", help="Set the board's Q_bias (one value).")
    ] = None,
    r: Annotated[
        str | None, typer.Option("--r", help="Set the board's R_measure (one value).")
    ] = None,
    foxglove: Annotated[
        bool,
        typer.Option(
            "--foxglove",
            help="Serve a live Foxglove view (WebSocket) while recording: the file's topics "
            "and schemas, /imu, /tilt and /truth thinned to 50 Hz; the file keeps every sample.",
        ),
    ] = False,
    foxglove_address: Annotated[
        str | None,
        typer.Option(
            "--foxglove-address",
            metavar="HOST:PORT",
            help="Where the live view listens (implies --foxglove; default 127.0.0.1:8765, "
            "0.0.0.0:8765 for other machines, port 0 for any free one).",
        ),
    ] = None,
) -> None:
    """Record a board's samples losslessly into an MCAP file."""
    from tiltlog.record import RecordOptions, parse_filter_value, record_session
    from tiltlog.recording.session import parse_ref_angles

    if foxglove and foxglove_address is None:
        from tiltlog.recording.live_view import DEFAULT_ADDRESS

        foxglove_address = DEFAULT_ADDRESS

    options = RecordOptions(
        port=port,
        output=output,
        duration_s=duration,
        rate_hz=rate,
        experiment=experiment,
        trial=trial,
        note=note,
        ref_angles=parse_ref_angles(ref_angles),
        force=force,
        live=sys.stderr.isatty() if live is None else live,
        q_angle=parse_filter_value("--q", q),
        q_bias=parse_filter_value("--q-bias", q_bias),
        r_measure=parse_filter_value("--r", r),
        foxglove=foxglove_address,
    )
    result = record_session(options, announce=lambda text: typer.echo(text, err=True))
    typer.echo(result.summary())


@app.command()
def ports() -> None:
    """List serial ports; likely tiltlog boards (RP2040, USB vendor 0x2E8A) are marked."""
    from tiltlog.recording.ports import describe_ports

    typer.echo(describe_ports())


@app.command(context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def simulate(
    ctx: typer.Context,
    scenario: Annotated[
        str, typer.Argument(help="static, long, angles, steps, wheel, or file (--path FILE.csv).")
    ],
    output: Annotated[Path, typer.Option("--output", "-o", help="MCAP file to write.")],
    force: Annotated[bool, typer.Option(help="Overwrite an existing output file.")] = False,
    trial: Annotated[int, typer.Option(help="Trial number.")] = 1,
) -> None:
    """Record from the simulated device at full speed.

    Scenario and device options follow as --name value, e.g. --seed 2 --rate 1000
    --duration 60 --rpm 30 --faults bitflip:1 (all of them: docs/simulator.md).
    """
    from tiltlog.cli.simulate import parse_scenario_args, simulate_to_file

    result = simulate_to_file(
        scenario,
        output,
        options=parse_scenario_args(list(ctx.args)),
        force=force,
        trial=trial,
        show_progress=sys.stderr.isatty(),
    )
    typer.echo(result.summary())


@app.command()
def info(
    file: Annotated[Path, typer.Argument(help="A tiltlog MCAP recording.")],
    json_out: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
) -> None:
    """Summarise a recording: duration, samples, rate, topics, link health, device, session."""
    from tiltlog.cli.info import describe_recording

    typer.echo(describe_recording(file, as_json=json_out))


# ---- replay ----
QOpt = Annotated[
    str | None, typer.Option("--q", help="Q_angle: a value, a list a,b,c or a range a:b:n[log].")
]
QBiasOpt = Annotated[str | None, typer.Option("--q-bias", help="Q_bias (same forms as --q).")]
ROpt = Annotated[str | None, typer.Option("--r", help="R_measure (same forms as --q).")]


@app.command()
def replay(
    files: Annotated[
        list[Path],
        typer.Argument(
            metavar="FILE...",
            help="Recordings; several are trials of one experiment, summarised as the study does.",
        ),
    ],
    q: QOpt = None,
    q_bias: QBiasOpt = None,
    r: ROpt = None,
    filter_: Annotated[
        str,
        typer.Option(
            "--filter",
            help="kalman, complementary, ahrs (roll/pitch via imufusion), or several: kalman,ahrs.",
        ),
    ] = "kalman",
    alpha: Annotated[float, typer.Option(help="Complementary filter: weight on the gyro.")] = 0.98,
    float32: Annotated[
        bool, typer.Option("--float32", help="Run the Kalman filter in float32, as the board does.")
    ] = False,
    metrics: Annotated[
        str | None,
        typer.Option(
            help="Metrics instead of the experiment's defaults, e.g. "
            "noise,drift,accuracy,steps,periodic,truth,axis."
        ),
    ] = None,
    from_s: Annotated[
        float | None,
        typer.Option(
            "--from",
            metavar="S",
            help="Score the noise from this device second for every estimate (default: each "
            "after its own filter's start-up).",
        ),
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="MCAP: the original topics plus one "
            "/replay/… topic per configuration (a folder for several files).",
        ),
    ] = None,
    csv: Annotated[Path | None, typer.Option(help="CSV of the replayed series, for R.")] = None,
    plot: Annotated[
        Path | None,
        typer.Option(
            help="A figure of the sweep (.png, .svg or .pdf): noise and step settling over one "
            "or two swept parameters, best and default marked."
        ),
    ] = None,
    jobs: Annotated[
        int,
        typer.Option(metavar="N", help="Replay N files at once, each in a process of its own."),
    ] = 1,
    memory: Annotated[
        str,
        typer.Option(
            metavar="SIZE",
            help="Memory for the replay's arrays (e.g. 512M, 4G): the recording's columns "
            "and one block of a sweep's series; a sweep runs in blocks of configurations "
            "that fit what the columns leave.",
        ),
    ] = "1G",
    restart_at_holds: Annotated[
        bool,
        typer.Option(
            "--restart-at-holds",
            help="Also score accuracy with the filters restarted at each hold from 0° (the "
            "study's Exp 3 procedure), in a second table.",
        ),
    ] = False,
    force: Annotated[
        bool,
        typer.Option(help="Overwrite existing output files, and write outputs larger than 1 GB."),
    ] = False,
) -> None:
    """Re-run filter configurations over recordings; print the study's metrics."""
    from tiltlog.estimation.blocks import parse_size
    from tiltlog.estimation.sweep import kalman_grid, split_names
    from tiltlog.outputs.replay_run import ReplayRequest, run_replay
    from tiltlog.replay import ReplayOptions

    options = ReplayOptions(
        configs=kalman_grid(q, q_bias, r),
        filters=split_names(filter_),
        alpha=alpha,
        precision="float32" if float32 else "float64",
        metrics=split_names(metrics) if metrics else None,
        score_from_s=from_s,
        memory_budget_bytes=parse_size(memory, "--memory"),
        restart_at_holds=restart_at_holds,
    )
    check_distinct_outputs({"--output": output, "--csv": csv, "--plot": plot})
    if plot is not None:  # before any work: a figure that cannot be drawn or written
        from tiltlog.outputs.figures.canvas import check_figure_path
        from tiltlog.outputs.figures.sweep import sweep_problem

        check_figure_path(plot, force=force, inputs=files)
        sweep_problem(options.configs, options.filters)
    run = run_replay(
        ReplayRequest(
            files=tuple(files),
            options=options,
            mcap_out=output,
            csv_out=csv,
            force=force,
            jobs=jobs,
        )
    )
    typer.echo(run.report(json_out))
    if plot is not None:
        from tiltlog.outputs.figures.sweep import plot_sweep

        plot_sweep(run.results, plot, force=force)
        if not json_out:  # stdout stays one JSON document
            typer.echo(f"Wrote {plot}")


@app.command()
def tune(
    files: Annotated[
        list[Path], typer.Argument(metavar="FILE...", help="Recordings to tune on (trials).")
    ],
    objective: Annotated[
        str,
        typer.Option(
            help="truth (least RMSE vs the simulator's truth), reference (least "
            "hold error vs reference angles), or noise (least noise within "
            "--max-settling)."
        ),
    ] = "noise",
    max_settling: Annotated[
        float,
        typer.Option(
            help="For --objective noise: the slowest settling allowed for every step, s "
            "(without step recordings: the filter's start-up)."
        ),
    ] = 1.0,
    q: QOpt = None,
    q_bias: QBiasOpt = None,
    r: ROpt = None,
    refine: Annotated[
        bool,
        typer.Option(
            "--refine/--no-refine",
            help="Refine the grid's best candidates off the grid (scipy's Nelder-Mead).",
        ),
    ] = True,
    top: Annotated[int, typer.Option(help="How many of the best to list.")] = 10,
    plot: Annotated[
        Path | None,
        typer.Option(
            help="A figure of the trade-off (.png, .svg or .pdf): every configuration's noise "
            "against its response time, the Pareto front, the best and the default."
        ),
    ] = None,
    force: Annotated[bool, typer.Option(help="Overwrite an existing --plot file.")] = False,
) -> None:
    """Search the Kalman configuration space; print the best and the trade-off."""
    from tiltlog.errors import TuneError
    from tiltlog.outputs.tune import TuneOptions, format_tune, no_winner_sentence
    from tiltlog.outputs.tune import tune as run_tune

    options = TuneOptions(
        objective=objective, max_settling_s=max_settling, q=q, q_bias=q_bias, r=r, refine=refine
    )
    if plot is not None:  # before any work
        from tiltlog.outputs.figures.canvas import check_figure_path

        check_figure_path(plot, force=force, inputs=files)
    result = run_tune(list(files), options, show_progress=sys.stderr.isatty())
    typer.echo(format_tune(result, top=top))
    if plot is not None:  # also without a winner: the trade-off that exists
        from tiltlog.outputs.figures.tradeoff import plot_tradeoff

        plot_tradeoff(result, plot, force=force)
        typer.echo(f"Wrote {plot}")
    if result.best is None:
        raise TuneError(no_winner_sentence(result))


@app.command()
def export(
    file: Annotated[Path, typer.Argument(help="A tiltlog MCAP recording.")],
    csv: Annotated[Path, typer.Option(help="The CSV file to write (R: read.csv()).")],
    topics: Annotated[
        str | None,
        typer.Option(help="Column groups: imu, tilt, truth, markers (default: all with data)."),
    ] = None,
    start: Annotated[float | None, typer.Option(help="From this many seconds in.")] = None,
    end: Annotated[float | None, typer.Option(help="Up to this many seconds in.")] = None,
    force: Annotated[bool, typer.Option(help="Overwrite an existing CSV file.")] = False,
) -> None:
    """Write a recording as one merged CSV table: time in seconds first, units in the names."""
    from tiltlog.estimation.sweep import split_names
    from tiltlog.outputs.export import ExportOptions, export_csv

    options = ExportOptions(
        topics=split_names(topics) if topics else None, start_s=start, end_s=end, force=force
    )
    result = export_csv(file, csv, options=options, show_progress=sys.stderr.isatty())
    for problem in result.problems:
        typer.echo(f"tiltlog: warning: {problem}", err=True)
    typer.echo(f"Wrote {result.rows} rows × {len(result.columns)} columns to {result.path}")


@app.command()
def recover(
    file: Annotated[Path, typer.Argument(help="An unfinished or damaged MCAP recording.")],
    output: Annotated[
        Path, typer.Option("--output", "-o", help="The complete, indexed copy to write.")
    ],
    force: Annotated[bool, typer.Option(help="Overwrite an existing output file.")] = False,
) -> None:
    """Rewrite an unfinished or damaged recording as a complete, indexed MCAP file with every
    message that can be salvaged. Exit code 0: nothing was lost; 3: the copy lacks something
    the recording once held (each loss is stated)."""
    from tiltlog.recording.recover import EXIT_SOMETHING_LOST
    from tiltlog.recording.recover import recover as recover_file

    result = recover_file(file, output, force=force)
    typer.echo(result.summary())
    if result.lost:
        raise typer.Exit(EXIT_SOMETHING_LOST)


@app.command()
def layout(
    output: Annotated[
        Path, typer.Option("--output", "-o", help="The Foxglove layout file (JSON) to write.")
    ] = Path("tiltlog-layout.json"),
    replay_file: Annotated[
        Path | None,
        typer.Option(
            "--replay",
            metavar="FILE.mcap",
            help="A file tiltlog replay -o wrote: plot each of its /replay/… topics (default: "
            "/replay/kalman, the topic of a replay of the default configuration).",
        ),
    ] = None,
    form: Annotated[
        str,
        typer.Option(
            "--format",
            help="app: the form Foxglove's Layouts → Import from file… reads; sdk: "
            "foxglove-sdk's foxglove.layouts form (its notebook and embedded viewers).",
        ),
    ] = "app",
    force: Annotated[bool, typer.Option(help="Overwrite an existing output file.")] = False,
) -> None:
    """Write a Foxglove layout for tiltlog recordings: the angles, the replayed
    configurations and link health plotted, the board in 3D, the log and the markers."""
    from tiltlog.files import atomic_output, check_output_path
    from tiltlog.outputs.foxglove_layout import FORMATS, layout_json, replayed_topics

    if form not in FORMATS:
        raise ConfigError(f"--format must be {' or '.join(FORMATS)}, not {form!r}.")
    check_output_path(output, force=force, inputs=[replay_file] if replay_file else [])
    text = layout_json(replayed_topics(replay_file) if replay_file else None, form=form)
    with atomic_output(output, force=force) as out:
        out.write(text.encode())
    if form == "app":
        typer.echo(
            f"Wrote {output}: in Foxglove, Layouts → Import from file…, then open a recording."
        )
    else:
        typer.echo(f"Wrote {output}: load it with foxglove.layouts (the SDK's form).")


@app.command("plot")
def plot_command(
    files: Annotated[
        list[Path],
        typer.Argument(
            metavar="FILE...",
            help="Recordings: one, or the trials of one experiment, drawn together.",
        ),
    ],
    output: Annotated[
        Path | None,
        typer.Option(
            "--output",
            "-o",
            help="The figure to write, .png, .svg or .pdf (default: STEM-KIND.png beside the "
            "first recording; STEM-trials-KIND.png for several).",
        ),
    ] = None,
    kind: Annotated[
        Kind | None,
        typer.Option(
            help="The figure to draw instead of the recordings' experiment's (noise for "
            "static and long, accuracy for angles, steps for steps, wheel for wheel, series "
            "for free)."
        ),
    ] = None,
    force: Annotated[bool, typer.Option(help="Overwrite an existing figure.")] = False,
) -> None:
    """Draw the study's figure of recordings: noise, accuracy, step responses, the wheel, or
    the angle against time."""
    from tiltlog.cli.plot import plot_files

    typer.echo(plot_files(files, output=output, kind=kind, force=force))


@app.command()
def demo(
    folder: Annotated[Path, typer.Option(help="Where to leave the recordings and outputs.")] = Path(
        "tiltlog-demo"
    ),
    trials: Annotated[int, typer.Option(help="Trials per experiment.")] = 3,
    profile: Annotated[
        str,
        typer.Option(
            help="The simulated bench: study (the study's, fitted to its table) or datasheet "
            "(the MPU6050's datasheet alone)."
        ),
    ] = "study",
    verbose: Annotated[
        bool, typer.Option(help="Every table replay makes, before the closing table.")
    ] = False,
    force: Annotated[bool, typer.Option(help="Overwrite the demo's files in the folder.")] = False,
) -> None:
    """The study's five experiments on the simulated device: record, replay, compare."""
    from tiltlog.cli.demo import run_demo

    result = run_demo(folder, trials=trials, profile=profile, force=force)
    typer.echo(result.report(verbose=verbose))


# ---- firmware ----
@firmware_app.command("install")
def firmware_install(
    port: Annotated[str, typer.Option("--port", "-p", help="The board's serial port.")],
    dry_run: Annotated[bool, typer.Option(help="Print the mpremote commands only.")] = False,
    timeout: Annotated[
        float,
        typer.Option(
            help="Seconds to give mpremote for the whole copy before saying the board did not "
            "answer (mpremote itself would wait for ever)."
        ),
    ] = 20.0,
) -> None:
    """Copy the tiltlog firmware onto a MicroPython board with mpremote.

    A board that does not answer (not running MicroPython, the wrong port) is given up on after
    --timeout seconds, 20 by default: the copy itself takes a few.
    """
    from tiltlog.cli.firmware_install import install, planned_command

    if dry_run:
        typer.echo(planned_command(port))
        return
    copied = install(port, timeout_s=timeout)
    typer.echo(f"Copied {', '.join(copied)} to {port}; the board restarts into tiltlog.")


def main() -> None:
    # (tiltlog record puts its own handler in place while it records, and this one back after)
    previous = signal.signal(signal.SIGTERM, signals.terminate)
    previous_int = signal.signal(signal.SIGINT, signals.interrupt)
    try:
        app()
    except TiltlogError as err:
        typer.echo(f"tiltlog: {err}", err=True)
        sys.exit(err.exit_code)
    except (KeyboardInterrupt, Terminated) as err:  # before or after a command
        stopped = Stopped(Stopped.signal_of(err), STOPPED)
        typer.echo(f"tiltlog: {stopped}", err=True)
        sys.exit(stopped.exit_code)
    finally:
        signal.signal(signal.SIGTERM, previous)  # (for a caller in the same process: tests)
        signal.signal(signal.SIGINT, previous_int)


if __name__ == "__main__":
    main()
