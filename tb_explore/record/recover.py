"""Reading a bag that a kill cut short, and rewriting what it holds as a complete bag.

A recording that is killed (``kill -9``, a power cut, a full disk) leaves an MCAP file
without its summary and footer: mcap's default (seeking) reader refuses it. Its stream
reader still reads it from the start, record by record, up to the first record the cut
left incomplete; every chunk written whole is read in full. ``salvage`` collects those
records; ``rewrite`` writes them into a valid bag (``python -m tb_explore bag recover``).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tb_explore.errors import TbExploreError
from tb_explore.record.bag import START_METADATA

RECOVERY_METADATA = "tb_explore_recovery"  # what the rewritten bag says of its recovery


@dataclass
class Salvage:
    """What a bag holds up to its first incomplete record."""

    path: Path
    size: int  # [bytes] of the file
    profile: str = ""
    library: str = ""
    schemas: dict[int, Any] = field(default_factory=dict)  # mcap Schema records by id
    channels: dict[int, Any] = field(default_factory=dict)  # mcap Channel records by id
    messages: list[Any] = field(default_factory=list)  # mcap Message records, file order
    metadata: list[Any] = field(default_factory=list)  # mcap Metadata records
    complete: bool = False  # the file ends with its footer
    problem: str = ""  # why reading stopped early ("" when complete)

    def metadata_named(self, name: str) -> dict[str, str]:
        """The last metadata record called ``name`` (empty when there is none)."""
        found: dict[str, str] = {}
        for record in self.metadata:
            if record.name == name:
                found = dict(record.metadata)
        return found

    def describe_cut(self) -> str:
        """One phrase: where the bag was cut and what was kept."""
        epoch = self.metadata_named(START_METADATA).get("epoch_ns", "0")
        epoch_ns = int(epoch) if epoch.isdigit() else 0
        last_ns = max((m.log_time for m in self.messages), default=epoch_ns)
        last = (last_ns - epoch_ns) / 1e9  # [s] simulated
        return (
            f"'{self.path}' was cut ({self.problem}): read {len(self.messages)} messages up "
            f"to t={last:.1f} s, its last complete chunk"
        )


def salvage(path: str | Path) -> Salvage:
    """Every record of the MCAP file at ``path`` up to its first incomplete one (a bag cut
    by a kill), read with mcap's stream reader. A file that is not MCAP at all is a
    one-line TbExploreError."""
    from mcap.exceptions import InvalidMagic
    from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    file = Path(path)
    try:
        size = file.stat().st_size
        fh = open(file, "rb")  # noqa: SIM115 (closed below)
    except OSError as exc:
        raise TbExploreError(f"cannot read the bag '{file}': {exc.strerror}") from None
    out = Salvage(file, size)
    footer = False
    with fh:
        try:
            for record in StreamReader(fh).records:
                if isinstance(record, Message):
                    out.messages.append(record)
                elif isinstance(record, Channel):
                    out.channels.setdefault(record.id, record)
                elif isinstance(record, Schema):
                    out.schemas.setdefault(record.id, record)
                elif isinstance(record, Metadata):
                    out.metadata.append(record)
                elif isinstance(record, Header):
                    out.profile, out.library = record.profile, record.library
                elif isinstance(record, Footer):
                    footer = True
            out.complete = footer  # and its closing magic was read
        except InvalidMagic:
            if not out.profile and not out.messages:
                raise TbExploreError(f"'{file}' is not an MCAP bag") from None
            out.problem = "bad bytes after its footer"
        except Exception as exc:  # a cut record: an early end, a torn chunk
            out.problem = (
                "it ends inside its closing magic" if footer else _why(exc, fh.tell(), size)
            )
    if not out.complete and not out.problem:
        out.problem = "no footer"
    return out


def _why(exc: BaseException, at: int, size: int) -> str:
    """Why reading stopped, in a few words."""
    from mcap.exceptions import EndOfFile

    if isinstance(exc, EndOfFile) or at >= size:
        return f"it ends at byte {size} inside a record"
    text = (str(exc).strip().splitlines() or [""])[0][:120]
    return f"{type(exc).__name__} near byte {at}: {text}".rstrip(": ")


def rewrite(found: Salvage, out: str | Path) -> int:
    """Write what ``found`` holds into a complete MCAP bag at ``out`` (through a temporary
    file, replaced at the end: ``out`` may be the cut bag itself); returns the number of
    messages written."""
    from mcap.writer import CompressionType, Writer

    target = Path(out)
    if not found.messages:
        raise TbExploreError(
            f"'{found.path}' holds no complete message to recover ({found.problem}; "
            "a run killed in its first seconds leaves none)"
        )
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
        with os.fdopen(fd, "wb") as fh:
            writer = Writer(fh, compression=CompressionType.ZSTD)
            writer.start(profile=found.profile, library=found.library or "tb_explore")
            schema_ids = {0: 0}
            for sid, schema in sorted(found.schemas.items()):
                schema_ids[sid] = writer.register_schema(schema.name, schema.encoding, schema.data)
            channel_ids = {}
            for cid, ch in sorted(found.channels.items()):
                if ch.schema_id not in schema_ids:
                    continue  # its schema was in the lost part
                channel_ids[cid] = writer.register_channel(
                    ch.topic, ch.message_encoding, schema_ids[ch.schema_id], dict(ch.metadata)
                )
            n = 0
            for msg in found.messages:
                if msg.channel_id in channel_ids:
                    writer.add_message(
                        channel_ids[msg.channel_id],
                        msg.log_time,
                        msg.data,
                        msg.publish_time,
                        msg.sequence,
                    )
                    n += 1
            for record in found.metadata:
                writer.add_metadata(record.name, dict(record.metadata))
            if not found.complete:
                last = max(m.log_time for m in found.messages)
                writer.add_metadata(
                    RECOVERY_METADATA,
                    {
                        "source": str(found.path),
                        "cut": found.problem,
                        "messages": str(n),
                        "last_log_time_ns": str(last),
                    },
                )
            writer.finish()
        os.replace(tmp, target)
        tmp = None
    except OSError as exc:
        raise TbExploreError(f"cannot write '{target}': {exc.strerror}") from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    return n
