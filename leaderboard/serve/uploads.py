"""A multipart upload streamed to disk under a size limit, hashed on the way (python-multipart's parser).

    upload = await receive_upload(request, settings.uploads, max_bytes=settings.max_upload_bytes)
    upload.fields["method"], upload.file_name, upload.size, upload.sha256
    final = upload.keep(settings.uploads)      # renamed to SHA256-RANDOM.EXT; else upload.discard()

The file part goes to ``UPLOADS/.part-*`` as it arrives; past ``max_bytes`` the transfer is
refused (413) and the part file removed, so nothing of an oversize or broken upload is kept. The
client's file name is checked (a plain name: no folder, no ``..``, no NUL; an extension the
scorer reads) and only ever recorded, never used as a path.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

SUFFIXES = (".jsonl", ".json", ".csv", ".parquet")
FIELD_BYTES = 4096  # the most a text field (method, split, links, csrf) may hold
MAX_FIELDS = 16
PART_PREFIX = ".part-"


class UploadError(Exception):
    """An upload refused with an HTTP status and one line."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def check_file_name(name: str) -> str:
    """``name`` if it is a plain file name with a suffix the scorer reads, else :class:`UploadError` (400)."""
    if not name:
        raise UploadError(400, "the file part has no file name")
    if "\x00" in name or any(ord(c) < 32 for c in name):
        raise UploadError(400, "the file name holds a NUL or control character")
    if "/" in name or "\\" in name or name in (".", "..") or name.startswith(".."):
        raise UploadError(400, f"the file name {name!r} must be a plain name, not a path")
    if len(name) > 255:
        raise UploadError(400, "the file name is longer than 255 characters")
    if not name.lower().endswith(SUFFIXES):
        raise UploadError(
            400, f"the file name {name!r} must end in {', '.join(SUFFIXES)} (the formats the scorer reads)"
        )
    return name


@dataclass
class Upload:
    """A received upload: its text fields and its file, still under a temporary name."""

    fields: dict[str, str] = field(default_factory=dict)
    file_name: str = ""
    part_path: Path | None = None
    size: int = 0
    sha256: str = ""

    def suffix(self) -> str:
        """The file's suffix, lowercase (``.jsonl``, ...)."""
        return next(s for s in SUFFIXES if self.file_name.lower().endswith(s))

    def keep(self, folder: Path) -> str:
        """Rename the part file to its stored name (sha256, a random part, the suffix); returns that name."""
        assert self.part_path is not None
        name = f"{self.sha256[:24]}-{secrets.token_hex(6)}{self.suffix()}"
        os.replace(self.part_path, folder / name)
        self.part_path = None
        return name

    def discard(self) -> None:
        """Remove the part file (if any)."""
        if self.part_path is not None:
            self.part_path.unlink(missing_ok=True)
            self.part_path = None


class _Receiver:
    """python-multipart callbacks: headers and fields into memory, the file part into a part file."""

    def __init__(self, folder: Path, max_bytes: int, file_field: str) -> None:
        self.folder = folder
        self.max_bytes = max_bytes
        self.file_field = file_field
        self.upload = Upload()
        self._header_name = b""
        self._header_value = b""
        self._headers: dict[bytes, bytes] = {}
        self._name = ""
        self._is_file = False
        self._value = bytearray()
        self._handle: Any = None
        self._digest: Any = None

    def on_part_begin(self) -> None:
        self._headers = {}
        self._value = bytearray()
        self._name = ""
        self._is_file = False

    def on_header_field(self, data: bytes, start: int, end: int) -> None:
        self._header_name += data[start:end]

    def on_header_value(self, data: bytes, start: int, end: int) -> None:
        self._header_value += data[start:end]

    def on_header_end(self) -> None:
        self._headers[self._header_name.strip().lower()] = self._header_value.strip()
        self._header_name = b""
        self._header_value = b""

    def on_headers_finished(self) -> None:
        from python_multipart.multipart import parse_options_header

        _, options = parse_options_header(self._headers.get(b"content-disposition", b""))
        try:
            self._name = options.get(b"name", b"").decode("utf-8")
        except UnicodeDecodeError:
            raise UploadError(400, "a form field name is not UTF-8") from None
        if self._name == self.file_field:
            if self.upload.part_path is not None:
                raise UploadError(400, f"the form has more than one {self.file_field!r} part")
            raw = options.get(b"filename")
            try:
                name = (raw or b"").decode("utf-8")
            except UnicodeDecodeError:
                raise UploadError(400, "the file name is not UTF-8") from None
            self.upload.file_name = check_file_name(name)
            self._is_file = True
            fd, tmp = tempfile.mkstemp(prefix=PART_PREFIX, dir=self.folder)
            self.upload.part_path = Path(tmp)
            self._handle = os.fdopen(fd, "wb")
            self._digest = hashlib.sha256()
        elif len(self.upload.fields) >= MAX_FIELDS:
            raise UploadError(400, f"the form has more than {MAX_FIELDS} fields")

    def on_part_data(self, data: bytes, start: int, end: int) -> None:
        chunk = data[start:end]
        if self._is_file:
            self.upload.size += len(chunk)
            if self.upload.size > self.max_bytes:
                raise UploadError(413, f"the file is larger than the server's limit of {_size(self.max_bytes)}")
            self._handle.write(chunk)
            self._digest.update(chunk)
        else:
            self._value += chunk
            if len(self._value) > FIELD_BYTES:
                raise UploadError(400, f"the form field {self._name!r} is longer than {FIELD_BYTES} bytes")

    def on_part_end(self) -> None:
        if self._is_file:
            self._handle.close()
            self._handle = None
            self.upload.sha256 = self._digest.hexdigest()
            self._is_file = False
            return
        try:
            self.upload.fields[self._name] = self._value.decode("utf-8")
        except UnicodeDecodeError:
            raise UploadError(400, f"the form field {self._name!r} is not UTF-8") from None

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None


def _size(n: int) -> str:
    return f"{n / (1 << 20):g} MiB" if n >= 1 << 20 else f"{n} bytes"


async def receive_upload(request: Any, folder: Path, max_bytes: int, file_field: str = "file") -> Upload:
    """Stream a ``multipart/form-data`` request body: fields into memory, the file into ``folder``.

    Raises :class:`UploadError` (400 malformed, 413 too large, 415 not multipart); on any error
    the part file is gone.
    """
    from python_multipart.multipart import MultipartParser, parse_options_header

    content_type, options = parse_options_header(request.headers.get("content-type", ""))
    boundary = options.get(b"boundary")
    if content_type != b"multipart/form-data" or not boundary:
        raise UploadError(415, "the request must be multipart/form-data with a boundary")
    length = request.headers.get("content-length")
    if length is not None and length.isdigit() and int(length) > max_bytes + MAX_FIELDS * FIELD_BYTES + 65536:
        raise UploadError(413, f"the upload is larger than the server's limit of {_size(max_bytes)}")
    folder.mkdir(parents=True, exist_ok=True)
    receiver = _Receiver(folder, max_bytes, file_field)
    callbacks = {
        name: getattr(receiver, name)
        for name in (
            "on_part_begin",
            "on_part_data",
            "on_part_end",
            "on_header_field",
            "on_header_value",
            "on_header_end",
            "on_headers_finished",
        )
    }
    parser = MultipartParser(boundary, callbacks)  # type: ignore[arg-type]
    try:
        async for chunk in request.stream():
            parser.write(chunk)
        parser.finalize()
        if receiver.upload.part_path is None:
            raise UploadError(400, f"the form has no {file_field!r} file part")
        if not receiver.upload.sha256:
            raise UploadError(400, "the upload ended inside the file part (truncated request)")
    except UploadError:
        receiver.close()
        receiver.upload.discard()
        raise
    except BaseException as error:  # a malformed body (the parser's error), a client gone mid-upload, ...
        from starlette.requests import ClientDisconnect

        receiver.close()
        receiver.upload.discard()
        if isinstance(error, ClientDisconnect):
            raise UploadError(400, "the client went away during the upload") from None
        if isinstance(error, Exception) and type(error).__module__.startswith("python_multipart"):
            raise UploadError(400, f"malformed multipart body ({error})") from None
        raise
    return receiver.upload


def remove_stale_parts(folder: Path) -> int:
    """Delete part files a killed server left behind; returns how many."""
    if not folder.is_dir():
        return 0
    stale = list(folder.glob(f"{PART_PREFIX}*"))
    for path in stale:
        path.unlink(missing_ok=True)
    return len(stale)
