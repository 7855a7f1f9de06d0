"""Complete a bag left by a killed (or failed) writer.

A killed recorder leaves MCAP files that stop somewhere after their last
complete chunk, with no summary, footer or ``metadata.yaml``. :func:`recover_bag`
reads each such file record by record, keeps every complete record (chunks
whose CRC checks, and messages outside chunks), stops at the first truncated or
undecodable one, writes the salvaged content as a finished MCAP file in place
of the old one and rewrites ``metadata.yaml`` from all the bag's files.
Complete files are left untouched, so recovering a healthy bag only rewrites
its metadata.
"""

from __future__ import annotations

import io
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Message, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer

from nao_gpdm.bag.metadata import METADATA_FILENAME, MetadataError, read_metadata, write_metadata
from nao_gpdm.bag.reader import (
    BagReadError,
    IncompleteBagError,
    _open_summary,
    mcap_files_in,
    metadata_from_mcap,
)

_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = 9  # opcode (1) + length (8)
_COMPRESSION = {"": CompressionType.NONE, "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}


@dataclass
class FileRecovery:
    """What happened to one file: ``complete`` (untouched) or ``recovered`` (rewritten)."""

    path: str
    status: str
    message_count: int
    chunk_count: int = 0
    loose_message_count: int = 0
    bad_chunk_count: int = 0
    orphan_message_count: int = 0
    discarded_bytes: int = 0
    stop_reason: str = ""


@dataclass
class RecoveryReport:
    """Per-file outcome and the bag's message count after recovery."""

    path: Path
    files: list[FileRecovery] = field(default_factory=list)
    message_count: int = 0

    @property
    def recovered_files(self) -> list[FileRecovery]:
        return [f for f in self.files if f.status == "recovered"]

    def summary(self) -> str:
        lines = [f"bag {self.path}: {self.message_count} messages in {len(self.files)} file(s)"]
        for f in self.files:
            line = f"  {f.path}: {f.status}, {f.message_count} messages"
            if f.status == "recovered":
                line += (
                    f" ({f.chunk_count} chunks, {f.loose_message_count} loose messages salvaged;"
                    f" {f.discarded_bytes} bytes discarded: {f.stop_reason})"
                )
                if f.bad_chunk_count:
                    line += f"; {f.bad_chunk_count} corrupt chunk(s) skipped"
                if f.orphan_message_count:
                    line += f"; {f.orphan_message_count} message(s) without channel dropped"
            lines.append(line)
        return "\n".join(lines)


def _is_complete(path: Path) -> bool:
    try:
        with open(path, "rb") as stream:
            _open_summary(stream, path)
    except IncompleteBagError:
        return False
    return True


class _Salvager:
    """Copy the complete records of a truncated MCAP into a new, finished MCAP writer."""

    def __init__(self, out: IO[bytes]) -> None:
        self._out = out
        self._writer: Writer | None = None
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._schema_map: dict[int, int] = {}  # old id -> id in the new file
        self._channel_map: dict[int, int] = {}
        self.profile = "ros2"
        self.compression = CompressionType.NONE
        self.message_count = 0
        self.orphan_count = 0

    def writer(self) -> Writer:
        if self._writer is None:
            self._writer = Writer(self._out, chunk_size=1 << 20, compression=self.compression)
            self._writer.start(profile=self.profile, library="nao_gpdm recover")
        return self._writer

    def add_record(self, record: object) -> None:
        if isinstance(record, Schema):
            self._schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            self._channels.setdefault(record.id, record)
        elif isinstance(record, Message):
            channel_id = self._new_channel_id(record.channel_id)
            if channel_id is None:
                self.orphan_count += 1
                return
            self.writer().add_message(
                channel_id=channel_id,
                log_time=record.log_time,
                data=record.data,
                publish_time=record.publish_time,
                sequence=record.sequence,
            )
            self.message_count += 1

    def _new_schema_id(self, old_id: int) -> int | None:
        if old_id == 0:
            return 0
        if old_id not in self._schema_map:
            schema = self._schemas.get(old_id)
            if schema is None:
                return None
            self._schema_map[old_id] = self.writer().register_schema(
                name=schema.name, encoding=schema.encoding, data=schema.data
            )
        return self._schema_map[old_id]

    def _new_channel_id(self, old_id: int) -> int | None:
        if old_id not in self._channel_map:
            channel = self._channels.get(old_id)
            if channel is None:
                return None
            schema_id = self._new_schema_id(channel.schema_id)
            if schema_id is None:
                return None
            self._channel_map[old_id] = self.writer().register_channel(
                topic=channel.topic,
                message_encoding=channel.message_encoding,
                schema_id=schema_id,
                metadata=dict(channel.metadata),
            )
        return self._channel_map[old_id]

    def finish(self) -> None:
        self.writer().finish()


def _salvage(src: Path, dst: Path) -> FileRecovery:
    size = src.stat().st_size
    report = FileRecovery(path=src.name, status="recovered", message_count=0)
    with open(src, "rb") as stream, open(dst, "xb", buffering=0) as out_raw:
        out = io.BufferedWriter(out_raw)
        salvager = _Salvager(out)
        good = 0
        stop = "end of file"
        if stream.read(len(_MAGIC)) != _MAGIC:
            stop = "no MCAP magic at the start"
        else:
            good = len(_MAGIC)
            while True:
                head = stream.read(_RECORD_HEAD)
                if len(head) == 0:
                    break
                if len(head) < _RECORD_HEAD:
                    stop = "truncated record header"
                    break
                opcode, length = struct.unpack("<BQ", head)
                if length > size - good - _RECORD_HEAD:
                    stop = f"truncated record (opcode 0x{opcode:02x})"
                    break
                body = stream.read(length)
                try:
                    records: list[object] = []
                    data = ReadDataStream(io.BytesIO(body))
                    if opcode == Opcode.HEADER:
                        header = Header.read(data)
                        salvager.profile = header.profile or salvager.profile
                    elif opcode == Opcode.SCHEMA:
                        records.append(Schema.read(data))
                    elif opcode == Opcode.CHANNEL:
                        records.append(Channel.read(data))
                    elif opcode == Opcode.MESSAGE:
                        records.append(Message.read(data, length))
                        report.loose_message_count += 1
                    elif opcode == Opcode.CHUNK:
                        chunk = Chunk.read(data)
                        try:
                            records.extend(breakup_chunk(chunk, validate_crc=True))
                        except (McapError, ValueError, struct.error, EOFError) as exc:
                            # A complete but corrupt chunk: skip it, later ones may be fine.
                            report.bad_chunk_count += 1
                            stop = f"corrupt chunk skipped ({exc})"
                            records = []
                        else:
                            report.chunk_count += 1
                            if report.chunk_count == 1:
                                salvager.compression = _COMPRESSION.get(
                                    chunk.compression, CompressionType.NONE
                                )
                    elif opcode in (Opcode.DATA_END, Opcode.FOOTER):
                        good += _RECORD_HEAD + length
                        stop = "end of data section"
                        break
                except (McapError, ValueError, struct.error, EOFError, UnicodeDecodeError) as exc:
                    stop = f"undecodable record (opcode 0x{opcode:02x}: {exc})"
                    break
                for record in records:
                    salvager.add_record(record)
                good += _RECORD_HEAD + length
        salvager.finish()
        out.flush()
        os.fsync(out_raw.fileno())
        out.detach()
    report.message_count = salvager.message_count
    report.orphan_message_count = salvager.orphan_count
    report.discarded_bytes = size - good
    report.stop_reason = stop
    return report


def recover_bag(path: str | os.PathLike[str], *, keep_original: bool = False) -> RecoveryReport:
    """Make the bag directory ``path`` complete again; returns what was salvaged.

    Each incomplete ``.mcap`` file is replaced by a finished one holding every
    complete chunk and loose message it had (the original is kept as
    ``<file>.orig`` when ``keep_original``); ``metadata.yaml`` is rewritten from
    all files, keeping ``custom_data`` and ``ros_distro`` of an old one.
    """
    bag = Path(path)
    if not bag.is_dir():
        raise BagReadError(f"{bag} is not a bag directory")
    files = mcap_files_in(bag)
    if not files:
        raise BagReadError(f"{bag} holds no .mcap file to recover")
    report = RecoveryReport(path=bag)
    for file_path in files:
        if _is_complete(file_path):
            report.files.append(FileRecovery(file_path.name, "complete", 0))
            continue
        tmp = file_path.with_name(file_path.name + ".recovering")
        if tmp.exists():
            tmp.unlink()  # left by an interrupted earlier recovery; the source is intact
        result = _salvage(file_path, tmp)
        if keep_original:
            os.replace(file_path, file_path.with_name(file_path.name + ".orig"))
        os.replace(tmp, file_path)
        report.files.append(result)

    custom_data, ros_distro = None, "jazzy"
    if (bag / METADATA_FILENAME).is_file():
        try:
            old = read_metadata(bag)
            custom_data, ros_distro = old.custom_data, old.ros_distro or ros_distro
        except MetadataError:
            pass
    metadata = metadata_from_mcap(files, custom_data=custom_data, ros_distro=ros_distro)
    for entry, file_meta in zip(report.files, metadata.files):
        entry.message_count = file_meta.message_count
    report.message_count = metadata.message_count
    write_metadata(bag, metadata)
    return report
