"""`tiltlog info`: the first thing to run on a file — what it holds and how healthy the link was."""

from __future__ import annotations

import json
from pathlib import Path

from tiltlog.errors import RecordingError
from tiltlog.recording.reader import Recording, open_recording


def recording_facts(rec: Recording) -> dict:
    """Everything `info` reports, as plain data (the --json output). Reads and checks every
    chunk: the samples counted are those replay and export load."""
    try:
        loaded = rec.load_samples()
    except RecordingError as err:
        loaded, no_samples = None, str(err)
    else:
        no_samples = None
    samples = len(loaded) if loaded is not None else 0
    topics = rec.readable_topic_counts()
    if loaded is not None and samples > 1:  # device time, first to last sample read
        duration = float(loaded.device_time_ns[-1] - loaded.device_time_ns[0]) * 1e-9
    else:
        duration = 0.0
    # n samples span n-1 intervals
    rate = (samples - 1) / duration if duration > 0 and samples > 1 else 0.0
    facts = {
        "file": str(rec.path),
        "complete": not rec.recovered,
        "problems": rec.problems() + ([no_samples] if no_samples else []),
        "samples_lost": sum(x.count or 0 for x in rec.sample_losses()),
        "duration_s": round(duration, 6),
        "samples": samples,
        "achieved_rate_hz": round(rate, 3),
        "topics": dict(sorted(topics.items())),
        "link": dict(rec.link_summary),
        "session": dict(rec.session),
        "device": rec.device.to_metadata() if rec.device else {},
        "boots": _boots(rec, loaded),
    }
    return facts


def _boots(rec: Recording, samples) -> list[dict]:
    """Where each boot (and device record) begins, with its calibration: the stretches replay,
    export and tune convert and filter separately (tiltlog.wire.device_info.device_spans)."""
    if rec.device is None or samples is None:
        return []  # nothing to place them on; the sample count says so
    time_s = samples.time_s
    return [
        {
            "boot": span.boot,
            "from_s": round(float(time_s[span.lo]), 6) if span.hi > span.lo else 0.0,
            "samples": span.hi - span.lo,
            "own_hello": span.own,
            "gyro_bias_counts": list(span.device.gyro_bias_counts),
            "q_angle": span.device.q_angle,
            "q_bias": span.device.q_bias,
            "r_measure": span.device.r_measure,
        }
        for span in rec.device_spans(samples)
    ]


def describe_recording(path: Path | str, *, as_json: bool = False) -> str:
    rec = open_recording(path)
    facts = recording_facts(rec)
    if as_json:
        return json.dumps(facts, indent=2)
    return format_facts(facts)


def format_facts(facts: dict) -> str:
    lines = [f"{facts['file']}"]
    for problem in facts["problems"]:
        lines.append(f"  PROBLEM: {problem}")
    if not facts["complete"] and not facts["problems"]:
        lines.append(
            "  NOTE: the file's index is missing or damaged; it was read record by record and "
            "nothing is missing."
        )
    if not facts["problems"]:
        lines.append(
            "  checked   every chunk's CRC, every metadata record and every frame's CRC-32"
        )
    session = facts["session"]
    where = ""
    if session.get("started_utc"):
        where += f", started {session['started_utc']}"
    if session.get("port"):
        where += f" on {session['port']}"
    lines.append(
        f"  session   {session.get('experiment', '?')}, trial {session.get('trial', '?')}{where}"
    )
    if session.get("note"):
        lines.append(f"  note      {session['note']}")
    if session.get("ref_angles_deg"):
        lines.append(f"  reference {session['ref_angles_deg']} deg")
    lost = f", {facts['samples_lost']} lost to damage" if facts["samples_lost"] else ""
    lines.append(
        f"  samples   {facts['samples']} over {facts['duration_s']:.3f} s "
        f"({facts['achieved_rate_hz']:.2f} Hz achieved){lost}"
    )
    link = facts["link"]
    if link:
        lines.append(
            f"  link      {link.get('frames_lost', '?')} frames lost "
            f"({link.get('loss_percent', '?')} %), {link.get('crc_errors', '?')} CRC errors, "
            f"{link.get('resets', '?')} resets, {link.get('bytes_discarded', '?')} bytes "
            f"discarded, {link.get('text_lines', '?')} text lines"
        )
    else:
        lines.append("  link      no link summary (the recording did not finish)")
    device = facts["device"]
    if device:
        lines.append(
            f"  device    firmware {device['firmware_version']}, uid {device['uid']}, "
            f"{device['sample_rate_hz']} Hz, ±{device['accel_range_g']} g, "
            f"±{device['gyro_range_dps']} °/s, DLPF {device['dlpf_cfg']}"
        )
        lines.append(f"  axes      {device['tilt_axes']}")
        q_angle, q_bias, r = (float(device[k]) for k in ("q_angle", "q_bias", "r_measure"))
        lines.append(
            f"  filter    Q_angle {q_angle:.6g}, Q_bias {q_bias:.6g}, R_measure {r:.6g} "
            "(on the board)"
        )
    boots = facts.get("boots", [])
    if len(boots) > 1:
        lines.append(f"  boots     {len(boots)} stretches, each with its own calibration:")
        for b in boots:
            bias = " ".join(f"{v:.2f}" for v in b["gyro_bias_counts"])
            own = "" if b["own_hello"] else " (no HELLO of its own: the previous one's)"
            lines.append(
                f"    boot {b['boot']} from {b['from_s']:.3f} s, {b['samples']} samples, gyro "
                f"bias {bias} counts, Q_angle {b['q_angle']:.6g}, Q_bias {b['q_bias']:.6g}, "
                f"R_measure {b['r_measure']:.6g}{own}"
            )
    lines.append("  topics")
    for topic, count in facts["topics"].items():
        lines.append(f"    {topic:<16} {count:>9}")
    return "\n".join(lines)
