"""The documentation site renders: index, an API page and a notebook page in headless Chromium.

The site is the one ``make docs`` built when ``ILTL_DOCS_SITE`` names it (``make test`` builds
it first and sets it); otherwise this module builds it itself, with ``mkdocs build --strict``
into a temporary folder, after writing the executed notebooks into ``docs/notebooks/`` with
``notebooks/build.py`` when they are missing or older than their sources. The site is served
on 127.0.0.1 and each page is opened in Debian's Chromium (``/usr/bin/chromium``, or
``ILTL_CHROMIUM``), driven through the DevTools protocol over a pipe
(``--remote-debugging-pipe``: the standard library only, no websocket, no network). A page
passes when it loads without console errors, uncaught exceptions, error log entries (a
failed resource load is one) or requests to any other host, shows its content, and its
screenshot is a PNG that is not one colour. Screenshots are written to
``ILTL_DOCS_SCREENSHOTS`` when set. The browser tests skip only when Chromium is not
installed. A last test checks that the API reference has every public module.
"""

from __future__ import annotations

import base64
import fcntl
import functools
import http.server
import io
import json
import os
import select
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = Path(os.environ.get("ILTL_CHROMIUM", "/usr/bin/chromium"))
WIDTH, HEIGHT = 1280, 900
FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-extensions", "--disable-default-apps", "--mute-audio", "--hide-scrollbars",
    f"--window-size={WIDTH},{HEIGHT}", "--remote-debugging-pipe",
]

needs_chromium = pytest.mark.skipif(
    not CHROMIUM.exists(),
    reason=f"no Chromium at {CHROMIUM} (Debian: apt-get install chromium; .ci/run does)",
)


# -- the site ---------------------------------------------------------------------------------


def _notebooks_fresh() -> bool:
    """Whether docs/notebooks holds exactly the executed notebooks of the current sources,
    none older than its source (a notebook of a removed source would stay in the menu)."""
    sources = sorted((REPO / "notebooks").glob("[0-9][0-9]_*.py"))
    built = REPO / "docs" / "notebooks"
    if {p.stem for p in built.glob("*.ipynb")} != {p.stem for p in sources}:
        return False
    return all((built / f"{src.stem}.ipynb").stat().st_mtime >= src.stat().st_mtime
               for src in sources) and bool(sources)


def _build_site(site: Path) -> None:
    if not _notebooks_fresh():
        build = REPO / "notebooks" / "build.py"
        if not build.exists():
            pytest.fail(f"{build} is missing: it writes the executed notebooks the site shows")
        shutil.rmtree(REPO / "docs" / "notebooks", ignore_errors=True)  # as make docs does
        subprocess.run([sys.executable, str(build), str(REPO / "docs" / "notebooks")],
                       cwd=REPO, check=True, timeout=600)
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, f"mkdocs build --strict failed:\n{run.stdout}\n{run.stderr}"


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    given = os.environ.get("ILTL_DOCS_SITE")
    if given:
        path = Path(given)
        if not path.is_absolute():
            path = REPO / path
        assert (path / "index.html").is_file(), f"ILTL_DOCS_SITE={given} has no index.html"
        return path
    path = tmp_path_factory.mktemp("docs") / "site"
    _build_site(path)
    return path


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: Any) -> None:
        pass


@pytest.fixture(scope="module")
def server(site: Path) -> Iterator[str]:
    handler = functools.partial(_Quiet, directory=str(site))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}"
    finally:
        httpd.shutdown()
        httpd.server_close()


# -- Chromium through the DevTools protocol over a pipe -----------------------------------------


class Browser:
    """Chromium with ``--remote-debugging-pipe``: JSON messages ended by NUL bytes, commands
    written to the browser's fd 3, responses and events read from its fd 4."""

    def __init__(self, profile: Path) -> None:
        r, self._to_browser = os.pipe()
        self._from_browser, w = os.pipe()
        # The browser's ends, moved above 4 so that a trampoline can make them fds 3 and 4
        # (without preexec_fn, which is unsafe beside the server's thread).
        high_r, high_w = (fcntl.fcntl(fd, fcntl.F_DUPFD, 64) for fd in (r, w))
        os.close(r)
        os.close(w)
        trampoline = (f"import os, sys; os.dup2({high_r}, 3); os.dup2({high_w}, 4); "
                      f"os.close({high_r}); os.close({high_w}); "
                      "os.execv(sys.argv[1], sys.argv[1:])")
        self.log = profile / "chromium.log"
        with open(self.log, "wb") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", trampoline, str(CHROMIUM), *FLAGS,
                 f"--user-data-dir={profile}", "about:blank"],
                stdin=subprocess.DEVNULL, stdout=log, stderr=log, pass_fds=(high_r, high_w))
        os.close(high_r)
        os.close(high_w)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []
        self.parent: dict[str, str] = {}  # a worker's session -> the session of its page

    def close(self) -> None:
        try:
            self.send("Browser.close", timeout=10)
        except Exception:  # noqa: BLE001 - closing anyway
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
        os.close(self._to_browser)
        os.close(self._from_browser)

    def _read(self, deadline: float) -> dict[str, Any] | None:
        """The next message, or None at the deadline."""
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([self._from_browser], [], [], left)
            if ready:
                chunk = os.read(self._from_browser, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"Chromium closed the pipe; see {self.log}:\n"
                                       f"{self.log.read_text(errors='replace')[-3000:]}")
                self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def send(self, method: str, params: dict[str, Any] | None = None, session: str | None = None,
             *, timeout: float = 30) -> dict[str, Any]:
        self._next_id += 1
        my_id = self._next_id
        msg: dict[str, Any] = {"id": my_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._to_browser, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read(deadline)
            if reply is None:
                raise TimeoutError(f"no reply to {method} within {timeout} s")
            if reply.get("id") == my_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            if "method" in reply:
                self._event(reply)

    def _event(self, event: dict[str, Any]) -> None:
        self.events.append(event)
        if event["method"] == "Target.attachedToTarget":
            # A worker (Material's search): its console and exceptions count as well.
            sid = event["params"]["sessionId"]
            self.parent[sid] = event.get("sessionId", "")
            for method in ("Runtime.enable", "Log.enable", "Runtime.runIfWaitingForDebugger"):
                self._post(method, sid)

    def _post(self, method: str, session: str) -> None:
        """A command whose reply is not awaited (it is read, and skipped, later)."""
        self._next_id += 1
        msg = {"id": self._next_id, "method": method, "params": {}, "sessionId": session}
        os.write(self._to_browser, json.dumps(msg).encode() + b"\0")

    def pump(self, seconds: float) -> None:
        """Read events for ``seconds``."""
        deadline = time.monotonic() + seconds
        while (msg := self._read(deadline)) is not None:
            if "method" in msg:
                self._event(msg)

    def of_page(self, session: str) -> list[dict[str, Any]]:
        """The events of the page ``session`` and of its workers."""
        return [e for e in self.events
                if e.get("sessionId") in (session, None) or
                self.parent.get(e.get("sessionId", "")) == session]

    def wait_for(self, method: str, session: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not any(e["method"] == method and e.get("sessionId") == session
                      for e in self.events):
            msg = self._read(deadline)
            if msg is None:
                raise TimeoutError(f"no {method} within {timeout} s")
            if "method" in msg:
                self._event(msg)


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Browser]:
    profile = tmp_path_factory.mktemp("chromium-profile")
    b = Browser(profile)
    try:
        b.send("Browser.getVersion", timeout=60)  # the browser is up
        yield b
    finally:
        b.close()
        shutil.rmtree(profile, ignore_errors=True)


def _problems(events: list[dict[str, Any]], origin: str) -> list[str]:
    """Console errors, uncaught exceptions, error log entries, failed or foreign requests."""
    out = []
    for e in events:
        method, p = e["method"], e.get("params", {})
        if method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p["args"])
            out.append(f"console.{p['type']}: {text}")
        elif method == "Runtime.exceptionThrown":
            d = p["exceptionDetails"]
            out.append(f"exception: {d.get('exception', {}).get('description', d.get('text'))}")
        elif method == "Log.entryAdded" and p["entry"]["level"] == "error":
            out.append(f"log: {p['entry']['text']} {p['entry'].get('url', '')}")
        elif method == "Network.requestWillBeSent":
            url = p["request"]["url"]
            if not url.startswith((origin + "/", "data:", "blob:", "about:")):
                out.append(f"request outside the site: {url}")
        elif method == "Network.loadingFailed" and not p.get("canceled"):
            out.append(f"failed request: {p.get('errorText')} ({p.get('type')})")
        elif method == "Network.responseReceived" and p["response"]["status"] >= 400:
            out.append(f"HTTP {p['response']['status']}: {p['response']['url']}")
    return out


def _colours(png: bytes) -> tuple[tuple[int, ...], int, float]:
    """Shape, number of distinct colours and share of pixels unlike the commonest colour."""
    from matplotlib import image

    rgb = (image.imread(io.BytesIO(png), format="png")[..., :3] * 255).round().astype(np.uint32)
    codes = (rgb[..., 0] << 16 | rgb[..., 1] << 8 | rgb[..., 2]).ravel()
    values, counts = np.unique(codes, return_counts=True)
    return rgb.shape, len(values), 1.0 - counts.max() / codes.size


# What each page must show, as a JavaScript expression that is true when it does.
PAGES = {
    "index": ("index.html", "document.querySelector('.md-content h1')?.textContent"
                  ".includes('iltl documentation') && document.querySelectorAll("
                  "'.md-tabs__link').length >= 3"),
    "api": ("api/toolkit/belief.html", "document.getElementById('toolkit.belief.update') !== null"
                                   " && document.querySelectorAll('.doc-object').length > 5"
                                   " && [...document.querySelectorAll('.doc-section-title')]"
                                   ".some(s => s.textContent.startsWith('Examples'))"),
    "notebook": (None, "document.querySelectorAll('.jupyter-wrapper .jp-OutputArea-output')"
                       ".length > 2 && document.querySelectorAll('.jupyter-wrapper "
                       ".jp-OutputArea-output svg, .jupyter-wrapper .jp-OutputArea-output img')"
                       ".length > 0"),
}
ALL_IMAGES_LOADED = "[...document.images].every(i => i.complete && i.naturalWidth > 0)"
# Where a screenshot is taken: the notebook's first picture (the automaton), with its cell.
SCROLL = {"notebook": "window.scrollTo(0, window.scrollY - 300 + document.querySelector("
                      "'.jupyter-wrapper .jp-RenderedSVG, .jupyter-wrapper .jp-RenderedImage')"
                      ".getBoundingClientRect().top)"}


def _notebook_page(site: Path) -> str:
    """The notebook page with a picture in its outputs (the automaton), else the first."""
    pages = sorted((site / "notebooks").glob("*.html"))
    assert pages, f"no notebook pages under {site / 'notebooks'}"
    for page in pages:
        html = page.read_text(encoding="utf-8")
        if 'data-mime-type="image/svg+xml"' in html or 'data-mime-type="image/png"' in html:
            return f"notebooks/{page.name}"
    return f"notebooks/{pages[0].name}"


@needs_chromium
@pytest.mark.parametrize("name", list(PAGES))
def test_page_renders(name: str, site: Path, server: str, browser: Browser,
                      tmp_path: Path) -> None:
    path, shows = PAGES[name]
    if path is None:
        path = _notebook_page(site)
    url = f"{server}/{path}"
    target = browser.send("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = browser.send("Target.attachToTarget", {"targetId": target, "flatten": True})[
        "sessionId"]
    try:
        browser.events.clear()
        for method in ("Page.enable", "Runtime.enable", "Log.enable", "Network.enable"):
            browser.send(method, session=session)
        browser.send("Target.setAutoAttach", {"autoAttach": True, "flatten": True,
                                              "waitForDebuggerOnStart": False}, session)
        browser.send("Emulation.setDeviceMetricsOverride", {
            "width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": False}, session)
        nav = browser.send("Page.navigate", {"url": url}, session)
        assert "errorText" not in nav, f"{url}: {nav['errorText']}"
        browser.wait_for("Page.loadEventFired", session, timeout=60)
        browser.pump(1.0)  # late scripts: the search index, the worker
        check = f"({shows}) && ({ALL_IMAGES_LOADED})"
        value = browser.send("Runtime.evaluate", {"expression": check, "returnByValue": True},
                             session)["result"].get("value")
        title = browser.send("Runtime.evaluate", {"expression": "document.title",
                                                  "returnByValue": True}, session)
        if value is True and name in SCROLL:
            browser.send("Runtime.evaluate", {"expression": SCROLL[name]}, session)
            browser.pump(0.3)
        shot = browser.send("Page.captureScreenshot", {"format": "png"}, session)
        png = base64.b64decode(shot["data"])
        browser.pump(0.2)
        problems = _problems(browser.of_page(session), server)
    finally:
        browser.send("Target.closeTarget", {"targetId": target})
    (tmp_path / f"{name}.png").write_bytes(png)
    if os.environ.get("ILTL_DOCS_SCREENSHOTS"):
        out = Path(os.environ["ILTL_DOCS_SCREENSHOTS"])
        out.mkdir(parents=True, exist_ok=True)
        (out / f"{name}.png").write_bytes(png)
    assert not problems, f"{url}:\n" + "\n".join(problems)
    assert value is True, f"{url} ({title['result'].get('value')!r}) does not show: {shows}"
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 10_000, f"{url}: a tiny screenshot"
    shape, n_colours, varied = _colours(png)
    assert shape == (HEIGHT, WIDTH, 3), f"{url}: screenshot of shape {shape}"
    assert n_colours >= 32 and varied >= 0.02, (
        f"{url}: a blank screenshot ({n_colours} colours, {varied:.1%} unlike the background)")


def test_api_reference_has_every_module() -> None:
    """Every public module of the three packages is rendered by some ``::: module`` of docs/api/
    (a page of the API reference, in the nav of mkdocs.yml, which the strict build checks)."""
    nav = (REPO / "mkdocs.yml").read_text(encoding="utf-8")
    shown = set()
    for page in (REPO / "docs" / "api").rglob("*.md"):
        name = page.relative_to(REPO / "docs").as_posix()
        assert f"- {name}\n" in nav, f"{name} is not in the nav of mkdocs.yml"
        for line in page.read_text(encoding="utf-8").splitlines():
            if line.startswith("::: "):
                shown.add(line[4:].strip())
    modules = set()
    for package in ("toolkit", "automata", "verification"):
        for path in (REPO / package).rglob("*.py"):
            parts = path.relative_to(REPO).with_suffix("").parts
            if any(part.startswith("_") for part in parts[:-1]):
                continue
            if parts[-1] == "__init__":
                modules.add(".".join(parts[:-1]))
            elif not parts[-1].startswith("_"):
                modules.add(".".join(parts))
    missing = sorted(modules - shown)
    assert not missing, f"modules without a page in docs/api/ (and mkdocs.yml's nav): {missing}"
    unknown = sorted(shown - modules)
    assert not unknown, f"docs/api/ renders modules that do not exist: {unknown}"
