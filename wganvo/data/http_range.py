"""Files on http(s) servers read in byte ranges, with retries: the transport of the KITTI download.

`RemoteFile` probes once whether the server honours `Range` (206) or ignores it (200); it raises
`DownloadError` at once on 404, 403 and other client errors, and `TransientError` on network
failures, short responses and 5xx/429/408, which `retry` turns into retries with exponential
backoff. Only http(s) URLs are fetched, redirects included. `download_file` fetches a whole file
resumably through a `.part` file beside it.
"""

from __future__ import annotations

import contextlib
import http.client
import os
import re
import socket
import ssl
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from urllib.parse import urlsplit

from wganvo.errors import DownloadError

CHUNK = 1 << 20  # bytes per network read
TRANSIENT_STATUS = frozenset({408, 425, 429, 500, 502, 503, 504})
USER_AGENT = "wganvo-download/0.1"


class TransientError(Exception):
    """A network failure worth retrying (connection dropped, timeout, 5xx, 429)."""


def check_http_url(url: str) -> None:
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise DownloadError(f"{url!r}: only http:// and https:// URLs are fetched")


class _HttpOnlyRedirects(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, req, fp, code, msg, headers, newurl):
        if urlsplit(newurl).scheme not in ("http", "https"):
            raise DownloadError(f"{req.full_url}: redirected to {newurl!r}, which is not http(s); refusing")
        return super().redirect_request(req, fp, code, msg, headers, newurl)


_OPENER = urllib.request.build_opener(_HttpOnlyRedirects)


def _http_error(url: str, e: urllib.error.HTTPError) -> Exception:
    if e.code in TRANSIENT_STATUS:
        return TransientError(f"HTTP {e.code} {e.reason}")
    if e.code == 404:
        return DownloadError(f"{url}: HTTP 404 Not Found (no such file on the server; check the base URL)")
    if e.code == 403:
        return DownloadError(
            f"{url}: HTTP 403 Forbidden (access refused; S3 hosts also answer 403 for a missing file: "
            "check the base URL)"
        )
    return DownloadError(f"{url}: HTTP {e.code} {e.reason}")


def _network_error(url: str, e: BaseException) -> Exception:
    reason = getattr(e, "reason", e)
    if isinstance(reason, ssl.SSLCertVerificationError):
        return DownloadError(f"{url}: TLS certificate verification failed ({reason.verify_message})")
    return TransientError(f"{type(reason).__name__}: {reason}")


_NETWORK_ERRORS = (urllib.error.URLError, http.client.HTTPException, OSError, socket.timeout)

_CONTENT_RANGE = re.compile(r"^bytes (\d+)-(\d+)/(\d+|\*)$")


class RemoteFile:
    """A file on an http(s) server, read in byte ranges. Call `probe()` before reading."""

    def __init__(self, url: str, timeout: float = 60.0):
        check_http_url(url)
        self.url = url
        self.timeout = timeout
        self.size: int | None = None
        self.ranges = False

    def _request(self, start: int | None = None, end: int | None = None):
        headers = {"User-Agent": USER_AGENT, "Accept-Encoding": "identity"}
        if start is not None:
            headers["Range"] = f"bytes={start}-" if end is None else f"bytes={start}-{end - 1}"
        request = urllib.request.Request(self.url, headers=headers)
        try:
            return _OPENER.open(request, timeout=self.timeout)
        except urllib.error.HTTPError as e:
            e.close()
            raise _http_error(self.url, e) from None
        except _NETWORK_ERRORS as e:
            raise _network_error(self.url, e) from None

    def probe(self) -> None:
        """Learn the size and whether Range is honoured, from one `Range: bytes=0-0` request."""
        with self._request(0, 1) as resp:
            if resp.status == 206:
                m = _CONTENT_RANGE.match(resp.headers.get("Content-Range", ""))
                if m is None or m.group(3) == "*":
                    raise DownloadError(f"{self.url}: 206 without a usable Content-Range header")
                self.size, self.ranges = int(m.group(3)), True
            else:
                length = resp.headers.get("Content-Length")
                self.size, self.ranges = (int(length) if length is not None else None), False

    @contextlib.contextmanager
    def open_range(self, start: int, end: int | None = None) -> Iterator[Iterator[bytes]]:
        """Yield an iterator over the bytes `[start, end)` (to the end of the file when `end` is None).

        On a server that ignores Range, the response is the whole file: the first `start` bytes are
        read and dropped, so resuming still works, at the cost of re-sending them. A response
        shorter than asked for raises `TransientError` when exhausted.
        """
        resp = self._request(start if start or end is not None else None, end)
        try:
            skip = 0
            if resp.status == 206:
                m = _CONTENT_RANGE.match(resp.headers.get("Content-Range", ""))
                if m is None or int(m.group(1)) != start:
                    raise DownloadError(
                        f"{self.url}: asked for bytes from {start}, got Content-Range "
                        f"{resp.headers.get('Content-Range')!r}"
                    )
            elif resp.status == 200:
                if self.ranges and start:
                    raise DownloadError(f"{self.url}: the server stopped honouring Range requests")
                skip = start
            else:
                raise DownloadError(f"{self.url}: unexpected HTTP {resp.status}")
            expected = None if end is None else end - start
            if expected is None and self.size is not None:
                expected = self.size - start
            yield self._chunks(resp, skip, expected)
        finally:
            resp.close()

    def _chunks(self, resp, skip: int, expected: int | None) -> Iterator[bytes]:
        got = 0
        try:
            while skip:
                dropped = resp.read(min(CHUNK, skip))
                if not dropped:
                    raise TransientError(f"connection closed while skipping to the resume point ({skip} bytes left)")
                skip -= len(dropped)
            while expected is None or got < expected:
                chunk = resp.read(CHUNK if expected is None else min(CHUNK, expected - got))
                if not chunk:
                    break
                got += len(chunk)
                yield chunk
        except _NETWORK_ERRORS as e:
            raise _network_error(self.url, e) from None
        if expected is not None and got < expected:
            raise TransientError(f"connection closed after {got} of {expected} bytes")

    def read(self, start: int, end: int) -> bytes:
        """The bytes `[start, end)` in memory (for end records and the central directory)."""
        with self.open_range(start, end) as chunks:
            return b"".join(chunks)


def retry(
    action: Callable[[], None],
    what: str,
    retries: int,
    backoff: float = 1.0,
    position: Callable[[], int] = lambda: 0,
    sleep: Callable[[float], None] = time.sleep,
) -> None:
    """Run `action` until it returns; on `TransientError` wait (exponential backoff) and retry.

    `position()` measures progress (bytes safely on disk, say): a failure after progress starts the
    count again, so a long download on a flaky link goes on as long as it moves forward, and gives
    up after `retries` failures in a row that brought nothing.
    """
    failures = 0
    while True:
        before = position()
        try:
            action()
            return
        except TransientError as e:
            failures = 1 if position() > before else failures + 1
            if failures > retries:
                raise DownloadError(f"{what}: {e} (gave up after {retries} retries)") from None
            sleep(min(30.0, backoff * 2 ** (failures - 1)))


def download_file(remote: RemoteFile, dest: Path, progress: Callable[[int], None] | None = None) -> None:
    """Fetch a whole file to `dest`, resumably: bytes go to `dest.part`, which continues from its
    size on the next try, and is renamed to `dest` once complete. Raises `TransientError`."""
    part = dest.with_name(dest.name + ".part")
    have = part.stat().st_size if part.exists() else 0
    if remote.size is not None and have > remote.size:
        part.unlink()
        have = 0
    if remote.size is None or have < remote.size:
        with open(part, "ab") as f, remote.open_range(have) as chunks:
            for chunk in chunks:
                f.write(chunk)
                if progress is not None:
                    progress(len(chunk))
    if remote.size is not None and part.stat().st_size != remote.size:
        raise TransientError(f"{dest.name}: have {part.stat().st_size} of {remote.size} bytes")
    os.replace(part, dest)
