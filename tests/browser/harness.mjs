// Processes for the browser tests: the real daemon (`llmaterial serve`) on an ephemeral port, the
// fake Ollama (`fake_llm_server`), Debian's chromium through playwright-core, and a watch on the
// page for console errors and failed requests. Every process started here is stopped by stopAll().
import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

export const CLI = process.env.LLMATERIAL_CLI || '/tmp/dash/llmaterial';
export const FAKE_LLM = process.env.FAKE_LLM_SERVER || '/tmp/dash/fake_llm_server';
export const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
export const ARTIFACTS = process.env.LLMATERIAL_BROWSER_ARTIFACTS || join(tmpdir(), 'llmaterial-browser-artifacts');
mkdirSync(ARTIFACTS, { recursive: true });

const children = new Set();
// A test run that dies (an assertion in a hook, Ctrl-C) still takes its processes along.
process.on('exit', () => { for (const c of children) c.kill('SIGKILL'); });
for (const sig of ['SIGINT', 'SIGTERM']) process.once(sig, () => process.exit(130));

/** Starts cmd and resolves with {child, url, lines} once it prints "listening on http://…". */
export function startListening(cmd, args, { timeoutMs = 60000, name = cmd } = {}) {
  return new Promise((resolve, reject) => {
    const child = spawn(cmd, args, { stdio: ['pipe', 'pipe', 'pipe'] });
    children.add(child);
    const lines = [];
    let err = '';
    let done = false;
    const timer = setTimeout(() => {
      if (done) return;
      done = true;
      child.kill('SIGKILL');
      reject(new Error(`${name}: no "listening on" within ${timeoutMs} ms\n${err}`));
    }, timeoutMs);
    let buf = '';
    child.stdout.on('data', (d) => {
      buf += d;
      let i;
      while ((i = buf.indexOf('\n')) >= 0) {
        const line = buf.slice(0, i);
        buf = buf.slice(i + 1);
        lines.push(line);
        const m = /listening on (http:\/\/\S+)/.exec(line);
        if (m && !done) {
          done = true;
          clearTimeout(timer);
          resolve({ child, url: m[1].replace(/\/$/, ''), lines, stderr: () => err });
        }
      }
    });
    child.stderr.on('data', (d) => { err += d; if (err.length > 200000) err = err.slice(-100000); });
    child.on('exit', (code, signal) => {
      children.delete(child);
      if (!done) {
        done = true;
        clearTimeout(timer);
        reject(new Error(`${name} exited (${code ?? signal}) before listening:\n${err}`));
      }
    });
  });
}

/** Sends SIGTERM and waits for the exit (SIGKILL after graceMs). */
export function stop(child, graceMs = 10000) {
  return new Promise((resolve) => {
    if (!child || child.exitCode !== null || child.signalCode !== null) return resolve();
    const t = setTimeout(() => child.kill('SIGKILL'), graceMs);
    child.once('exit', () => { clearTimeout(t); resolve(); });
    child.kill('SIGTERM');
  });
}

export async function stopAll() {
  await Promise.all([...children].map((c) => stop(c)));
}

export function tempDir(prefix) {
  const d = mkdtempSync(join(tmpdir(), prefix));
  return { path: d, remove: () => rmSync(d, { recursive: true, force: true }) };
}

/** The fake Ollama: streams thinking then content; its answer cites the first two chunks offered. */
export async function startFakeLlm(extra = []) {
  return startListening(FAKE_LLM, ['--piece-delay-ms', '60', '--watch-stdin', '1', ...extra], { name: 'fake_llm_server' });
}

/** The daemon with --demo in dataDir, reasoning with the fake LLM at llmUrl (or built-in); optionally with a token. */
export async function startDaemon(dataDir, { llmUrl, port = 0, demo = true, tokenFile } = {}) {
  const args = ['serve', '--port', String(port), '--data-dir', dataDir, '--workers', '2'];
  if (demo) args.push('--demo');
  if (tokenFile) args.push('--token-file', tokenFile);
  if (llmUrl) args.push('--llm', 'ollama', '--ollama-url', llmUrl, '--model', 'qwen3:8b');
  const d = await startListening(CLI, args, { name: 'llmaterial serve', timeoutMs: 120000 });
  d.port = Number(new URL(d.url).port);
  d.demo = join(dataDir, 'demo');
  return d;
}

export async function launchBrowser() {
  return chromium.launch({ executablePath: CHROMIUM, args: ['--headless', '--no-sandbox', '--disable-gpu'] });
}

/**
 * Records every console error, page error, failed request and HTTP response >= 400 of page.
 * `problems()` answers them as strings; `allow(re)` ignores those matching re from then on.
 */
export function watchPage(page) {
  const seen = [];
  const allowed = [];
  const add = (s) => { if (!allowed.some((re) => re.test(s))) seen.push(s); };
  page.on('console', (m) => { if (m.type() === 'error') add(`console error: ${m.text()}`); });
  page.on('pageerror', (e) => add(`page error: ${e.message}`));
  page.on('requestfailed', (r) => add(`request failed: ${r.method()} ${r.url()} (${r.failure()?.errorText})`));
  page.on('response', (r) => { if (r.status() >= 400) add(`HTTP ${r.status()}: ${r.request().method()} ${r.url()}`); });
  return {
    problems: () => [...seen],
    allow: (re) => allowed.push(re),
    clear: () => { seen.length = 0; },
  };
}

/** Plain fetch against the daemon (for the test's own view of the truth). */
export async function getJson(url) {
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status} ${await r.text()}`);
  return r.json();
}
