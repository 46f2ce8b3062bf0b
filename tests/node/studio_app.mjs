// Foxglove Studio 1.48 (npm's @foxglove/studio-base bundle, hosted by studio/index.html)
// in headless Chromium (Debian's /usr/bin/chromium, driven by playwright-core), against
// a live `swarm-launch run --view --commands --allow-origin http://127.0.0.1:PORT`, for
// tests/tests/viewer.rs. It serves the app on 127.0.0.1:PORT, reads the view's URL from
// RUN/view.url (the token never leaves this process: not on the command line, not in its
// output; screenshots mask the app's data-source address), and walks a user's steps:
//
//   refused    the app opened with the URL's token replaced by zeros
//   connected  the app opened with the URL
//   parameter  fluid.max_speed set to VALUE in the layout's Parameters panel
//   click1     the 3D panel's Publish tool ("Click to publish"), then a click at
//              (70 %, 30 %) of the panel
//   click2     the same at (30 %, 70 %)
//
// After each step it prints one JSON line ({"step", what the page shows, "shot": the
// screenshot's path, "panel": the 3D panel's alone}) and waits for a line on stdin before
// the next, so the test can look at the CCL in between. Every wait is bounded; on any
// failure it prints {"error"} and exits 1, the browser closed. Chromium's profile is
// SHOTS/profile, so the test can tell whether a browser outlived this process.
//
// usage: node studio_app.mjs RUN_DIR SHOTS_DIR PORT VALUE
import { createServer } from "node:http";
import { readFile, mkdir } from "node:fs/promises";
import { dirname, extname, join, normalize } from "node:path";
import { createInterface } from "node:readline";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const here = dirname(fileURLToPath(import.meta.url));
const [runDir, shots, portArg, value] = process.argv.slice(2);
const port = Number(portArg);
const CHROMIUM = process.env.CHROMIUM ?? "/usr/bin/chromium";
// Without these Chromium stalls on this closed network (tests/README's machine notes).
const FLAGS = [
  "--no-sandbox",
  "--disable-gpu",
  "--disable-quic",
  "--no-first-run",
  "--disable-background-networking",
  "--disable-component-update",
  "--disable-sync",
];
const TYPES = {
  ".html": "text/html",
  ".js": "text/javascript",
  ".wasm": "application/wasm",
  ".png": "image/png",
  ".ttf": "font/ttf",
  ".json": "application/json",
};

let server;
let context;
// Whatever we print, without the token: after `token=` (plain or URL-encoded), and any
// run of 8 or more of its characters elsewhere (the app shows the address's tail apart).
let secret = "";
const redact = (text) =>
  text
    .replaceAll(/token(=|%3D)[0-9a-fA-F]+/g, "token$1…")
    .replaceAll(/[0-9a-fA-F]{8,}/g, (m) => (secret && secret.includes(m.toLowerCase()) ? "…" : m));
const finish = async (code, line) => {
  if (line) console.log(JSON.stringify(line));
  await context?.close().catch(() => {});
  server?.close();
  process.exit(code);
};
// The whole walk, at most 240 s: then the browser goes, whatever it was doing.
setTimeout(() => finish(1, { error: "studio_app.mjs: over 240 s" }), 240_000).unref();
process.on("SIGTERM", () => finish(1, { error: "SIGTERM" }));

function serve() {
  const files = {
    "/": join(here, "studio/index.html"),
    "/layout.json": join(runDir, "view-layout.json"),
    "/vendor/react.production.min.js": join(here, "node_modules/react/umd/react.production.min.js"),
    "/vendor/react-dom.production.min.js": join(
      here,
      "node_modules/react-dom/umd/react-dom.production.min.js",
    ),
  };
  const assets = join(here, "node_modules/@foxglove/studio-base");
  server = createServer(async (req, res) => {
    const path = normalize(new URL(req.url, "http://host").pathname);
    const file = files[path] ?? (path.startsWith("/assets/") ? join(assets, path) : undefined);
    try {
      const body = await readFile(file);
      res.writeHead(200, { "content-type": TYPES[extname(file)] ?? "application/octet-stream" });
      res.end(body);
    } catch {
      res.writeHead(404);
      res.end();
    }
  });
  return new Promise((ok, fail) => {
    server.once("error", fail);
    server.listen(port, "127.0.0.1", ok);
  });
}

const lines = createInterface({ input: process.stdin })[Symbol.asyncIterator]();
async function report(line) {
  console.log(JSON.stringify(line));
  const next = await lines.next();
  if (next.done) await finish(1, { error: "stdin closed" });
}

// Polls `probe` every 250 ms until it returns a truthy value, at most `ms`.
async function until(what, ms, probe) {
  const end = Date.now() + ms;
  for (;;) {
    const got = await probe().catch(() => undefined);
    if (got) return got;
    if (Date.now() > end) throw new Error(`${what}: not within ${ms / 1000} s`);
    await new Promise((r) => setTimeout(r, 250));
  }
}

// What the Data source sidebar shows: its topic rows ("/swarm/robots" -> its rate) and
// the text of its Problems tab.
async function sidebar(page) {
  const text = await page.evaluate(() => document.body.innerText);
  const rows = {};
  const l = text.split("\n");
  for (let i = 0; i < l.length; i++) {
    if (/^\/[a-z/]+$/.test(l[i]) && /\./.test(l[i + 1] ?? "")) {
      // name, schema, then the count and the rate ("—" before any message).
      rows[l[i]] = { schema: l[i + 1], count: l[i + 2], rate: l[i + 3] };
    }
  }
  return rows;
}

// The text of the Data source sidebar with its Problems tab open, read for up to `ms`
// until it names a problem; with its screenshot as NAME when given.
async function problems(page, ms, name) {
  const tab = page.getByRole("tab", { name: /Problems/ }).first();
  await tab.click();
  const sidebar = tab.locator("xpath=ancestor::*[.//*[text()='Data source']][1]");
  const end = Date.now() + ms;
  let text = "";
  do {
    await page.waitForTimeout(250);
    text = await sidebar.innerText().catch(() => "");
  } while (!/Connection failed|token/.test(text) && Date.now() < end);
  const shot = name ? await shoot(page, name) : {};
  await page.getByRole("tab", { name: /Topics/ }).first().click();
  return { problems: redact(text), ...shot };
}

// Screenshots with the app's data-source address masked (it holds the token).
async function shoot(page, name) {
  const shot = join(shots, `${name}.png`);
  const panelShot = join(shots, `${name}-3d.png`);
  // The element with the address, and its parent: the app cuts the address in the
  // middle and shows its tail (the token's last characters) beside it.
  // Only a real token: our refusal of the zeros stays readable.
  const mask = [page.getByText(/token=(?!0{8})[0-9a-f]{8}/).locator("xpath=..")];
  await markPanel(page);
  await page.screenshot({ path: shot, mask });
  await panel(page).screenshot({ path: panelShot });
  return { shot, panel: panelShot };
}

// The 3D panel's canvas: the largest on the page (the Plot draws on a smaller one).
const panel = (page) => page.locator('canvas[data-fluidswarm="3d"]');
const markPanel = (page) =>
  page.evaluate(() => {
    const all = [...document.querySelectorAll("canvas")];
    const area = (c) => c.getBoundingClientRect().width * c.getBoundingClientRect().height;
    all.sort((a, b) => area(b) - area(a));
    all.forEach((c, i) => c.toggleAttribute("data-fluidswarm", false));
    if (all[0]) all[0].setAttribute("data-fluidswarm", "3d");
    return all.length;
  });

async function open(url) {
  const page = await context.newPage();
  page.on("pageerror", (e) => console.error("page error:", redact(String(e)).slice(0, 300)));
  const address = `http://127.0.0.1:${port}/?ds=foxglove-websocket&ds.url=${encodeURIComponent(url)}`;
  await page.goto(address, { timeout: 30_000 });
  await until("the app mounted", 60_000, async () =>
    page.evaluate(() => window.__hostError ?? window.__hostMounted),
  ).then((m) => {
    if (m !== true) throw new Error(`the host page failed: ${m}`);
  });
  await until("the 3D panel", 60_000, async () => (await markPanel(page)) > 0);
  return page;
}

async function publishAt(page, fx, fy) {
  const tool = page.locator('[title="Click to publish"]');
  await until("the 3D panel's Publish tool", 20_000, async () => (await tool.count()) > 0);
  await tool.first().click();
  await until("the Publish tool armed", 5_000, async () =>
    (await page.locator('[title="Click to cancel"]').count()) > 0,
  );
  const box = await panel(page).boundingBox();
  await page.mouse.click(box.x + box.width * fx, box.y + box.height * fy);
  await page.waitForTimeout(1000);
}

async function main() {
  const url = (await readFile(join(runDir, "view.url"), "utf8")).trim();
  const token = new URL(url).searchParams.get("token") ?? "";
  if (token.length < 32) throw new Error("view.url holds no token");
  secret = token.toLowerCase();
  const wrong = url.replace(token, "0".repeat(token.length));
  await mkdir(shots, { recursive: true });
  await serve();
  context = await chromium.launchPersistentContext(join(shots, "profile"), {
    executablePath: CHROMIUM,
    headless: true,
    args: FLAGS,
    viewport: { width: 1600, height: 900 },
    timeout: 60_000,
  });

  // The control: a wrong token. Give the app the time it takes to connect (and retry).
  const refused = await open(wrong);
  await refused.waitForTimeout(8000);
  const refusedRows = await sidebar(refused);
  const r = await problems(refused, 10_000, "1-refused");
  await refused.close();
  await report({ step: "refused", topics: Object.keys(refusedRows), ...r });

  const page = await open(url);
  const rows = await until("/swarm/robots receiving", 30_000, async () => {
    const got = await sidebar(page);
    return /Hz/.test(got["/swarm/robots"]?.rate ?? "") ? got : undefined;
  });
  await page.waitForTimeout(2000);
  const { problems: okProblems } = await problems(page, 2_000);
  const c = await shoot(page, "2-connected");
  await report({
    step: "connected",
    topics: Object.keys(rows),
    robots_rate: rows["/swarm/robots"].rate,
    problems: okProblems,
    ...c,
  });

  const name = page.getByText("fluid.max_speed", { exact: true });
  await until("fluid.max_speed in the Parameters panel", 20_000, async () => (await name.count()) > 0);
  const row = name.first().locator("xpath=ancestor::tr[1]");
  const input = row.locator("textarea");
  const before = await input.inputValue();
  await input.scrollIntoViewIfNeeded();
  await input.click();
  await page.keyboard.press("Control+A");
  await page.keyboard.type(value);
  // The panel's "Submit change" button (a check mark) sends it.
  await row.getByRole("button", { name: "Submit change" }).click({ timeout: 10_000 });
  const shown = await until("the panel showing the new value", 15_000, async () => {
    const v = (await row.locator("textarea").inputValue()).trim();
    const pending = await row.getByRole("button", { name: "Submit change" }).count();
    return v === value && pending === 0 ? v : undefined;
  });
  await page.waitForTimeout(1000);
  const p = await shoot(page, "3-parameter");
  await report({ step: "parameter", before, shown, ...p });

  await publishAt(page, 0.7, 0.3);
  await report({ step: "click1", at: [0.7, 0.3], ...(await shoot(page, "4-click1")) });
  await publishAt(page, 0.3, 0.7);
  await report({ step: "click2", at: [0.3, 0.7], ...(await shoot(page, "5-click2")) });
  await finish(0, { step: "done" });
}

main().catch((e) => finish(1, { error: redact(String(e?.message ?? e)) }));
