"""Open xrobot's HTML pages (a table's ``table.html``, a run's ``report.html``) in a real headless
browser and check what a reader would see: no console error, every video plays, nothing wider than
the window, no chart text outside its chart; screenshots saved.

Needs Playwright for Python (the ``pages`` extra) and a Chromium; Playwright's own browser download
is not needed: point it at Debian's headless shell::

    apt-get install chromium-headless-shell
    pip install 'xrobot[pages]'            # playwright
    python scripts/check_pages.py runs/table2/table.html runs/my_run/report.html --shots /tmp/shots
    python scripts/check_pages.py --samples /tmp/pages --shots /tmp/shots   # pages of made-up numbers

``--samples DIR`` first writes a ``table.html`` (Table 2's layout: eight rows of four variants,
zeros among them, the paper's numbers) and a ``report.html`` (every training chart, the
encoder-gradient one included, and two captioned rollout videos) from made-up numbers with
xrobot's own writers, then checks those. Exit status 1 on any problem, each one printed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

CHROMIUM = "/usr/bin/chromium-headless-shell"

#: Run in the page: what overflows the window, and chart text that lies outside its SVG.
_LAYOUT_JS = """(width) => {
  const out = {scrollWidth: document.documentElement.scrollWidth, wide: [], clipped: []};
  for (const el of document.body.querySelectorAll("*")) {
    const r = el.getBoundingClientRect();
    if (r.width > 0 && r.right > width + 0.5 && !el.closest("svg")) {
      out.wide.push(`${el.tagName.toLowerCase()}${el.className ? "." + el.className : ""} right ${r.right.toFixed(0)}`);
    }
  }
  for (const svg of document.querySelectorAll("svg")) {
    const box = svg.getBoundingClientRect();
    if (box.right > width + 0.5) out.wide.push(`svg ${svg.getAttribute("aria-label")} right ${box.right.toFixed(0)}`);
    for (const t of svg.querySelectorAll("text")) {
      const r = t.getBoundingClientRect();
      if (r.width === 0) continue;
      if (r.left < box.left - 1 || r.right > box.right + 1 || r.top < box.top - 1 || r.bottom > box.bottom + 1) {
        out.clipped.push(`"${t.textContent}" in "${svg.getAttribute("aria-label")}"`);
      }
    }
  }
  return out;
}"""

#: Run in the page: play every video for a moment; what each did.
_VIDEOS_JS = """async () => {
  const results = [];
  for (const v of document.querySelectorAll("video")) {
    v.muted = true;
    let error = null;
    try { await v.play(); } catch (e) { error = String(e); }
    const t0 = performance.now();
    while (!error && v.currentTime < 0.2 && !v.ended && performance.now() - t0 < 5000) {
      await new Promise((r) => setTimeout(r, 50));
    }
    v.pause();
    results.push({src: v.currentSrc.split("/").slice(-2).join("/"), time: v.currentTime,
                  width: v.videoWidth, height: v.videoHeight,
                  error: error || (v.error ? `media error ${v.error.code}` : null)});
  }
  return results;
}"""


def check_page(browser, path: Path, shots: Path, width: int = 1280) -> list[str]:
    """Problems found on the page at ``path`` (an empty list: none); saves its screenshots."""
    problems: list[str] = []
    page = browser.new_page(viewport={"width": width, "height": 900})
    page.on("console", lambda m: problems.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.on("requestfailed", lambda r: problems.append(f"request failed: {r.url} ({r.failure})"))
    page.goto(path.resolve().as_uri(), wait_until="load")
    layout = page.evaluate(_LAYOUT_JS, width)
    if layout["scrollWidth"] > width:
        problems.append(f"the page is {layout['scrollWidth']} px wide in a {width} px window")
    problems += [f"wider than the window: {w}" for w in layout["wide"][:10]]
    problems += [f"chart text outside its chart: {c}" for c in layout["clipped"][:20]]
    videos = page.evaluate(_VIDEOS_JS)
    for v in videos:
        if v["error"] or v["time"] <= 0 or not v["width"]:
            problems.append(f"video {v['src']} did not play: {v}")
    page.evaluate("() => { for (const v of document.querySelectorAll('video')) v.currentTime = 0.5; }")
    page.wait_for_timeout(300)
    name = f"{path.parent.name}_{path.stem}"
    shots.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(shots / f"{name}_window.png"))
    page.screenshot(path=str(shots / f"{name}_full.png"), full_page=True)
    sortable = page.query_selector("table.sortable thead button")
    if sortable is not None:  # a click sorts, without an error
        sortable.click()
        page.wait_for_timeout(100)
    print(f"{path}: {len(videos)} videos played, page {layout['scrollWidth']} px wide, "
          f"{len(problems)} problems; screenshots {shots / name}_*.png")
    page.close()
    return problems


def write_samples(out: Path) -> list[Path]:
    """A ``table.html`` and a ``report.html`` of made-up numbers, written by xrobot's own code."""
    import numpy as np

    import maze.tables  # noqa: F401  (registers the maze tables)
    from xrobot.pipeline.summary import training_charts
    from xrobot.report import write_report
    from xrobot.table import get_table, plan_table, write_table
    from xrobot.video import caption, write_mp4

    rng = np.random.default_rng(0)
    run = plan_table(get_table("table2"), out=out / "table", device="cpu")
    for i, c in enumerate(run.cells):
        # gama fails everywhere on D medium: a zero bar
        rate = 0.0 if (c.row_label, c.variant.label) == ("D medium", "gama") else float(rng.uniform(0, 1))
        c.metrics = {"success_rate": rate, "source_success_rate": float(rng.uniform(0.6, 1)),
                     "alignment": {"alignment_mse": float(rng.uniform(0, 2))},
                     "evaluation": {"outcomes": {"success": int(50 * rate), "stalled": 50 - int(50 * rate)}}}
    write_table(run, ["table2", "--protocol", "cpu"])
    run_dir = out / "run"
    (run_dir / "videos").mkdir(parents=True, exist_ok=True)
    episodes = []
    for i, ok in enumerate((True, False)):
        frames = [np.full((96, 96, 3), (40 + 4 * t) % 255, np.uint8) for t in range(30)]
        frames = [caption(f, f"UR5e task 4 ep {i}" + (" SUCCESS" if ok and t > 20 else "")) for t, f in enumerate(frames)]
        video = write_mp4(run_dir / "videos" / f"UR5e_task4_ep{i:03d}.mp4", frames, fps=10)
        episodes.append({"index": i, "success": ok, "unstable": False, "video": str(video)})
    epochs = 30
    down = lambda a, b: list(a * np.exp(-np.arange(epochs) / 8) + b + 0.02 * rng.normal(size=epochs))
    history = {"bc_loss": down(1.0, 0.1), "bc_loss_domain0": down(0.9, 0.08), "bc_loss_domain1": down(1.1, 0.12),
               "adv_loss": down(0.05, 0.01), "disc_loss": list(0.69 + 0.01 * rng.normal(size=epochs)),
               "disc_accuracy": list(0.5 + 0.03 * rng.normal(size=epochs)),
               "encoder_grad_bc": down(2.0, 0.3), "encoder_grad_align": down(0.5, 0.2),
               "latent_norm": list(3 + 0.05 * rng.normal(size=epochs))}
    metrics = {"phases": {"align": {"history": history}, "adapt": {"history": {"bc_loss": down(0.5, 0.05)}},
                          "align_no_adv": {"history": {"disc_accuracy": list(np.minimum(1, 0.6 + 0.05 * np.arange(epochs)))}}},
               "evaluation": {"episodes": episodes}}
    write_report(run_dir, metrics, {"transfer": {"robot": "UR5e"}}, [("zero-shot success", "0.50")],
                 training_charts(metrics))
    return [out / "table" / "table.html", run_dir / "report.html"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("pages", nargs="*", type=Path, help="HTML pages to check (table.html, report.html)")
    p.add_argument("--samples", type=Path, metavar="DIR", help="first write sample pages into DIR and check them too")
    p.add_argument("--shots", type=Path, default=Path("page-screenshots"), metavar="DIR",
                   help="where the screenshots go (default ./page-screenshots)")
    p.add_argument("--browser", default=os.environ.get("XROBOT_CHROMIUM", CHROMIUM),
                   help=f"the Chromium binary (default {CHROMIUM}, or $XROBOT_CHROMIUM)")
    p.add_argument("--width", type=int, default=1280, help="the window's width in px (default 1280)")
    args = p.parse_args(argv)
    pages = list(args.pages)
    if args.samples:
        pages += write_samples(args.samples)
    if not pages:
        p.error("name pages to check, or --samples DIR")
    missing = [str(x) for x in pages if not x.is_file()]
    if missing:
        print(f"no such page: {', '.join(missing)}", file=sys.stderr)
        return 2
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("Playwright is not installed: pip install 'xrobot[pages]'", file=sys.stderr)
        return 2
    if not Path(args.browser).is_file():
        print(f"no Chromium at {args.browser}: apt-get install chromium-headless-shell, or pass --browser",
              file=sys.stderr)
        return 2
    problems: dict[str, list[str]] = {}
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=args.browser)
        print(f"Chromium {browser.version} (Playwright), window {args.width} px wide")
        for page in pages:
            problems[str(page)] = check_page(browser, page, args.shots, args.width)
        browser.close()
    bad = {k: v for k, v in problems.items() if v}
    for page, found in bad.items():
        print(f"\n{page}:")
        for problem in found:
            print(f"  {problem}")
    print("OK" if not bad else f"FAILED: {sum(map(len, bad.values()))} problems on {len(bad)} pages")
    (args.shots / "check_pages.json").write_text(json.dumps(problems, indent=2))
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
