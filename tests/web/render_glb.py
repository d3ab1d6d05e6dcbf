"""Render a .glb in headless Chromium with three.js (tests/web/viewer.html) to a PNG.

    from render_glb import render
    info = render("scene.glb", "shot.png", width=640, height=480)

or  python tests/web/render_glb.py scene.glb shot.png [width height]

Needs `npm ci --prefix tests/web` (three.js in tests/web/node_modules) and a Chromium
(`chromium` on PATH, or $CHROMIUM). WebGL runs on SwiftShader (CPU), no GPU needed.

How: a local http.server on 127.0.0.1 (ES modules and fetch need http, not file://) serves
tests/web/ at /web/, the repository's examples/ at /examples/ and the directory of the .glb
at /glb/. Chromium is driven over the
DevTools protocol on a pipe (--remote-debugging-pipe: commands on fd 3, replies on fd 4,
each JSON message ended by a NUL byte): set the viewport to width x height at device scale
1, open the viewer, wait until it sets document.title to 'done' (or 'error: ...'), then
Page.captureScreenshot. Waiting on the page's own signal is what makes this deterministic;
Chromium's one-shot `--screenshot` fires on its own schedule.
"""
import base64
import fcntl
import functools
import http.server
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse

WEB_DIR = os.path.dirname(os.path.abspath(__file__))
EXAMPLES_DIR = os.path.join(os.path.dirname(os.path.dirname(WEB_DIR)), "examples")

CHROMIUM_FLAGS = [
    "--headless=new",
    "--no-sandbox",                # running as root in a container
    "--disable-gpu",               # no GPU here: WebGL goes to ANGLE on SwiftShader instead
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",  # Chromium >= 137 needs it to allow WebGL on SwiftShader
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-extensions",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--mute-audio",
    "--force-color-profile=srgb",  # screenshot pixels = canvas pixels, no display profile
    "--force-device-scale-factor=1",
    "--remote-debugging-pipe",
]


class RenderError(RuntimeError):
    pass


def srgb_to_linear(c):
    """Screenshot bytes (0..255) to linear values: the inverse of the viewer's output transform."""
    import numpy as np
    c = np.asarray(c, np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


class _Handler(http.server.SimpleHTTPRequestHandler):
    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map,
                      ".js": "text/javascript", ".mjs": "text/javascript",
                      ".glb": "model/gltf-binary", ".png": "image/png", ".json": "application/json"}

    def __init__(self, *args, roots=None, **kw):
        self.roots = roots
        super().__init__(*args, directory=WEB_DIR, **kw)

    def translate_path(self, path):
        path = urllib.parse.unquote(urllib.parse.urlsplit(path).path)
        for prefix, root in self.roots.items():
            if path.startswith(prefix + "/"):
                rel = os.path.normpath(path[len(prefix) + 1:]).lstrip(os.sep)
                if rel.startswith(".."):
                    break
                return os.path.join(root, rel)
        return os.path.join(tempfile.gettempdir(), "nonexistent-" + os.urandom(4).hex())

    def end_headers(self):
        self.send_header("Cache-Control", "no-store")
        super().end_headers()

    def log_message(self, *args):  # keep test output quiet
        pass


class _Server:
    def __init__(self, roots):
        handler = functools.partial(_Handler, roots=roots)
        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self.port = self.httpd.server_address[1]
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()


class _DevTools:
    """Minimal DevTools-protocol client over Chromium's --remote-debugging-pipe."""

    def __init__(self, to_chrome, from_chrome):
        self.wfd, self.rfd = to_chrome, from_chrome
        self.next_id = 0
        self.replies, self.events = {}, []
        self.cond = threading.Condition()
        self.closed = False
        threading.Thread(target=self._reader, daemon=True).start()

    def _reader(self):
        buf = b""
        while True:
            try:
                chunk = os.read(self.rfd, 65536)
            except OSError:
                chunk = b""
            if not chunk:
                with self.cond:
                    self.closed = True
                    self.cond.notify_all()
                return
            buf += chunk
            while b"\0" in buf:
                raw, buf = buf.split(b"\0", 1)
                msg = json.loads(raw)
                with self.cond:
                    if "id" in msg:
                        self.replies[msg["id"]] = msg
                    else:
                        self.events.append(msg)
                    self.cond.notify_all()

    def call(self, method, params=None, session=None, timeout=30.0):
        with self.cond:
            self.next_id += 1
            mid = self.next_id
        msg = {"id": mid, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        data = json.dumps(msg).encode() + b"\0"
        while data:
            data = data[os.write(self.wfd, data):]
        deadline = time.monotonic() + timeout
        with self.cond:
            while mid not in self.replies:
                left = deadline - time.monotonic()
                if self.closed or left <= 0:
                    raise RenderError(f"no reply to {method} ({'pipe closed' if self.closed else 'timeout'})")
                self.cond.wait(left)
            reply = self.replies.pop(mid)
        if "error" in reply:
            raise RenderError(f"{method} failed: {reply['error']}")
        return reply.get("result", {})


def _chromium():
    exe = os.environ.get("CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser") \
        or shutil.which("google-chrome")
    if not exe:
        raise RenderError("no chromium found (install Debian's chromium or set $CHROMIUM)")
    return exe


def _page_messages(events):
    out = []
    for e in events:
        p = e.get("params", {})
        if e.get("method") == "Runtime.consoleAPICalled":
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
            out.append(f"console.{p.get('type')}: {text}")
        elif e.get("method") == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            out.append("exception: " + (d.get("exception", {}).get("description") or d.get("text", "")))
        elif e.get("method") == "Log.entryAdded":
            entry = p.get("entry", {})
            if "GPU stall due to ReadPixels" not in entry.get("text", ""):
                out.append(f"log.{entry.get('level')}: {entry.get('text')} {entry.get('url', '')}")
    return out


def _stderr_tail(path, lines=40):
    try:
        with open(path, errors="replace") as f:
            text = f.read().splitlines()
    except OSError:
        return ""
    noise = ("dbus/", "Fontconfig", "GPU stall due to ReadPixels")
    return "\n".join(l for l in text if not any(n in l for n in noise))[-6000:] if text else ""


def render(glb_path, png_path, width=640, height=480, timeout=120, query=None, keep_profile=False,
           page="/web/viewer.html"):
    """Render glb_path with tests/web/viewer.html to png_path (width x height pixels).

    query: extra viewer parameters, e.g. {"mode": "original", "pi": "0"}. page: another page
    to open instead (e.g. "/examples/three/index.html"; /glb/ serves the .glb's folder), which
    must signal through document.title as the viewer does.
    Returns the viewer's info dict (three revision, GL renderer, camera, lightmaps applied,
    centre pixel). Raises RenderError, with the page's messages and Chromium's stderr, when
    the page reports an error, when `timeout` seconds pass, or when Chromium dies.
    """
    glb_path = os.path.abspath(glb_path)
    png_path = os.path.abspath(png_path)
    if not os.path.isfile(glb_path):
        raise FileNotFoundError(glb_path)
    if not os.path.isfile(os.path.join(WEB_DIR, "node_modules", "three", "build", "three.module.js")):
        raise RenderError(f"three.js is not installed: run `npm ci --prefix {WEB_DIR}`")
    if os.path.exists(png_path):
        os.remove(png_path)

    # the example page's node_modules are the tests' own copy of three
    roots = {"/web": WEB_DIR, "/glb": os.path.dirname(glb_path),
             "/examples/three/node_modules": os.path.join(WEB_DIR, "node_modules"), "/examples": EXAMPLES_DIR}
    profile = tempfile.mkdtemp(prefix="rb-chromium-")
    stderr_path = os.path.join(profile, "stderr.txt")
    start = time.monotonic()
    proc = dt = None
    # pipes for the DevTools protocol. Chromium wants them on fds 3 and 4; bash puts them
    # there (no preexec_fn, which is unsafe while other threads run, e.g. the http server)
    to_r, to_w = os.pipe()
    from_r, from_w = os.pipe()
    child_in = fcntl.fcntl(to_r, fcntl.F_DUPFD_CLOEXEC, 10)  # >= 10: cannot collide with 3/4
    child_out = fcntl.fcntl(from_w, fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(to_r)
    os.close(from_w)
    bash = shutil.which("bash") or "/bin/bash"

    try:
        with _Server(roots) as server, open(stderr_path, "wb") as err:
            q = {"glb": "/glb/" + urllib.parse.quote(os.path.basename(glb_path)),
                 "w": str(width), "h": str(height), **(query or {})}
            url = f"http://127.0.0.1:{server.port}{page}?" + urllib.parse.urlencode(q)
            cmd = [_chromium(), *CHROMIUM_FLAGS, f"--window-size={width},{height}",
                   f"--user-data-dir={profile}", "about:blank"]
            remap = f'exec "$0" "$@" 3<&{child_in} 4>&{child_out} {child_in}<&- {child_out}>&-'
            proc = subprocess.Popen([bash, "-c", remap, *cmd], stdin=subprocess.DEVNULL, stdout=err,
                                    stderr=err, pass_fds=(child_in, child_out))
            os.close(child_in)
            os.close(child_out)
            child_in = child_out = None
            dt = _DevTools(to_w, from_r)

            def left():
                return max(1.0, timeout - (time.monotonic() - start))

            target = dt.call("Target.createTarget", {"url": "about:blank"}, timeout=left())["targetId"]
            session = dt.call("Target.attachToTarget", {"targetId": target, "flatten": True},
                              timeout=left())["sessionId"]
            for method in ("Runtime.enable", "Log.enable", "Page.enable"):
                dt.call(method, session=session, timeout=left())
            dt.call("Emulation.setDeviceMetricsOverride",
                    {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
                    session=session, timeout=left())
            dt.call("Page.navigate", {"url": url}, session=session, timeout=left())

            title = ""
            while True:
                if time.monotonic() - start > timeout:
                    raise RenderError(f"timeout after {timeout}s waiting for the viewer (title {title!r})")
                if proc.poll() is not None:
                    raise RenderError(f"chromium exited with code {proc.returncode}")
                title = dt.call("Runtime.evaluate", {"expression": "document.title", "returnByValue": True},
                                session=session, timeout=left())["result"].get("value", "")
                if title == "done" or title.startswith("error"):
                    break
                time.sleep(0.1)
            if title != "done":
                detail = dt.call("Runtime.evaluate",
                                 {"expression": "document.body && document.body.dataset.error",
                                  "returnByValue": True}, session=session, timeout=left())
                raise RenderError(f"viewer failed: {title}\n{detail['result'].get('value') or ''}")
            info = json.loads(dt.call("Runtime.evaluate",
                                      {"expression": "document.body.dataset.info", "returnByValue": True},
                                      session=session, timeout=left())["result"]["value"])
            shot = dt.call("Page.captureScreenshot",
                           {"format": "png", "fromSurface": True,
                            "clip": {"x": 0, "y": 0, "width": width, "height": height, "scale": 1}},
                           session=session, timeout=left())
            tmp = png_path + ".part"
            with open(tmp, "wb") as f:
                f.write(base64.b64decode(shot["data"]))
            os.replace(tmp, png_path)
            try:
                dt.call("Browser.close", timeout=5)
            except RenderError:
                pass
            info["seconds"] = round(time.monotonic() - start, 2)
            return info
    except (RenderError, OSError) as e:  # OSError: e.g. a broken pipe when chromium died
        messages = "\n".join(_page_messages(dt.events)) if dt else ""
        raise RenderError(f"{e}\n--- page messages ---\n{messages}\n"
                          f"--- chromium stderr ---\n{_stderr_tail(stderr_path)}") from None
    finally:
        for fd in (child_in, child_out, to_w):  # closing our end of fd 3 also tells chromium to quit
            if fd is not None:
                os.close(fd)
        if proc is not None:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        os.close(from_r)  # after chromium is gone, so the reader thread has seen EOF
        if not keep_profile:
            shutil.rmtree(profile, ignore_errors=True)


if __name__ == "__main__":
    if len(sys.argv) not in (3, 5):
        sys.exit("usage: render_glb.py in.glb out.png [width height]")
    size = [int(a) for a in sys.argv[3:5]] or [640, 480]
    print(json.dumps(render(sys.argv[1], sys.argv[2], *size), indent=1))
