"""`tiltlog recover`: an unfinished or damaged recording rewritten as a complete, indexed one.

The anchor is `mcap recover` of the official MCAP CLI: every message that can be salvaged is
copied, in its chunk, with its channel and schema, and the file gets the summary section its
recorder never wrote, so every MCAP reader opens it. What tiltlog adds: the checks of
tiltlog.recording.mcap_scan and .reader (chunk CRCs, metadata CRCs, every frame's CRC-32), the
recording's metadata in its order, and a link summary that says what was lost (the keys
layout.LINK_RECOVERED_FROM, LINK_SAMPLES_LOST and LINK_LOST), which replay, export and info of
the recovered file report.

Chunk boundaries are kept: each chunk of the source becomes one chunk of the copy (in its chunk
group, layout.chunk_group), so a later cut or flipped byte costs it as little as it would have
cost the original.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tiltlog import __version__
from tiltlog.errors import RecordingError
from tiltlog.files import atomic_output, check_output_path
from tiltlog.recording import layout
from tiltlog.recording.mcap_writer import McapWriter
from tiltlog.recording.reader import open_recording

# The exit code of `tiltlog recover` when the copy lacks something the source once held
# (documented in docs/recording.md, "Reliability"); 0 when nothing was lost.
EXIT_SOMETHING_LOST = 3


@dataclass(frozen=True)
class RecoverResult:
    source: Path
    path: Path
    messages: int
    samples: int
    metadata: int
    problems: tuple[str, ...]  # one sentence per kind of loss; empty: nothing was lost

    @property
    def lost(self) -> bool:
        return bool(self.problems)

    def summary(self) -> str:
        head = (
            f"Recovered {self.messages} messages ({self.samples} samples) and {self.metadata} "
            f"metadata records from {self.source} into {self.path}"
        )
        if not self.lost:
            return head + "; nothing was lost."
        return head + ". Lost: " + " ".join(self.problems)


def recover(source: Path | str, output: Path | str, *, force: bool = False) -> RecoverResult:
    """Writes every salvageable message and metadata record of source into output."""
    source, output = Path(source), Path(output)
    check_output_path(output, force=force, inputs=[source])
    recording = open_recording(source)
    scan = recording.scan
    try:
        samples = len(recording.load_samples())
    except RecordingError:
        samples = 0  # (a file cut before its first second: still worth its metadata)
    messages = 0
    with atomic_output(output, force=force) as out:
        writer = McapWriter(
            out,
            profile=scan.profile or layout.PROFILE,
            library=f"{scan.library or 'unknown'}; recovered by {layout.LIBRARY_PREFIX} "
            f"{__version__}",
        )
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for cid, channel in sorted(scan.channels.items()):
            schema = scan.schemas.get(channel.schema_id)
            if schema is not None and schema.id not in schema_ids:
                schema_ids[schema.id] = writer.add_schema(schema.name, schema.encoding, schema.data)
            channel_ids[cid] = writer.add_channel(
                channel.topic,
                channel.message_encoding,
                schema_ids.get(channel.schema_id, 0),
                dict(channel.metadata),
                chunk_group=layout.chunk_group(channel.topic),
            )
        # chunks and metadata in the order the source holds them
        items = [(c.offset, 0, c) for c in scan.chunks] + [(m.offset, 1, m) for m in scan.metadata]
        for _offset, kind, item in sorted(items, key=lambda x: (x[0], x[1])):
            if kind == 1:
                if item.name != layout.META_LINK_SUMMARY:  # replaced by the one below
                    writer.add_metadata(item.name, item.metadata)
                continue
            for message in scan.chunk_messages(item) or ():
                if message.channel_id in channel_ids:
                    writer.add_message(
                        channel_ids[message.channel_id],
                        message.log_time,
                        message.data,
                        message.publish_time,
                        message.sequence,
                    )
                    messages += 1
            writer.flush_chunk()
        scan.readable_message_counts()  # every chunk checked, so the problems are complete
        problems = tuple(recording.problems(hint_recover=False))
        lost = sum(x.count or 0 for x in recording.sample_losses())
        writer.add_metadata(
            layout.META_LINK_SUMMARY, _link_summary(recording, samples, lost, problems)
        )
        kept = sum(1 for m in scan.metadata if m.name != layout.META_LINK_SUMMARY) + 1
        writer.finish()
    return RecoverResult(source, output, messages, samples, kept, problems)


def _link_summary(recording, samples: int, lost: int, problems: tuple[str, ...]) -> dict:
    """The source's link summary (or, from a file never closed, what can be known), saying
    what was lost. ``samples`` counts what the recorder stored, so a reader of the copy counts
    the same loss (tiltlog.recording.reader) and reports it as recovered."""
    summary = dict(recording.link_summary)
    if "samples" not in summary:
        summary["samples"] = str(samples + lost)
    summary[layout.LINK_RECOVERED_FROM] = str(recording.path)
    summary[layout.LINK_SAMPLES_LOST] = str(lost)
    summary[layout.LINK_LOST] = " ".join(problems) if problems else "nothing"
    return summary
