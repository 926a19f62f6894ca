// Browser tests of the dashboard (web/): Debian's chromium driven by playwright-core against the
// real daemon (`llmaterial serve --demo` on an ephemeral port) reasoning with the fake Ollama
// (fake_llm_server), so the reasoning really streams over /ws. Run alone: see docs/dashboard.md.
import { after, before, describe, it } from 'node:test';
import assert from 'node:assert/strict';
import { copyFileSync, mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { createRequire } from 'node:module';
import { join } from 'node:path';
import {
  ARTIFACTS, getJson, launchBrowser, startDaemon, startFakeLlm, stop, stopAll, tempDir, watchPage,
} from './harness.mjs';

const require = createRequire(import.meta.url);
const AXE = join(require.resolve('axe-core'), '..', 'axe.min.js');
const DOCS_SHOTS = process.env.LLMATERIAL_DOCS_SCREENSHOTS || '';   // also copy these here (docs/screenshots)
const DOCS_NAMES = ['dashboard-full-1366x768', 'dashboard-full-1920x1080', 'panel-measurement-1366x768', 'panel-knowledge-analysis-1366x768',
  'dashboard-live-1366x768', 'panel-live-1366x768'];
const PARAM_KEYS = ['range_m', 'velocity_mps', 'angle_deg', 'snr_db', 'rcs_m2', 'reflection_coefficient',
  'fresnel_coefficient', 'relative_permittivity'];
const GEOMETRY = '{"shape": "cylinder", "radius_m": 0.04, "height_m": 0.1, "hollow": true}';

let tmp, llm, daemon, browser, dataDir;

before(async () => {
  tmp = tempDir('llmaterial-browser-');
  dataDir = join(tmp.path, 'data');
  llm = await startFakeLlm();
  daemon = await startDaemon(dataDir, { llmUrl: llm.url });
  browser = await launchBrowser();
});

after(async () => {
  if (browser) await browser.close();
  await stopAll();
  if (tmp) tmp.remove();
});

/** A fresh page at the given size, watched for console errors and failed requests, connected. */
async function openPage(width = 1366, height = 768) {
  const context = await browser.newContext({ viewport: { width, height } });
  const page = await context.newPage();
  const watch = watchPage(page);
  const frames = [];
  page.on('websocket', (ws) => ws.on('framereceived', (f) => {
    try { frames.push(JSON.parse(f.payload)); } catch { /* binary or not JSON */ }
  }));
  await page.goto(`${daemon.url}/`);
  await page.waitForSelector('#ws-state[data-state="open"]', { timeout: 15000 });
  await page.waitForFunction(() => document.querySelectorAll('[data-testid="kb-documents"] > li').length > 0);
  return { page, watch, frames, close: () => context.close() };
}

function writeDoc(name, text) {
  const p = join(tmp.path, name);
  writeFileSync(p, text);
  return p;
}

async function chooseCapture(page, object = 'glass_cup') {
  await page.setInputFiles('[data-testid="capture-file-input"]', join(daemon.demo, 'objects', object, 'capture.bin'));
  await page.setInputFiles('[data-testid="background-file-input"]', join(daemon.demo, 'background.bin'));
  await page.setInputFiles('[data-testid="cfg-file-input"]', join(daemon.demo, 'radar.cfg'));
  await page.fill('[data-testid="geometry-input"]', GEOMETRY);
}

/** Clicks Start (or presses Enter on it with keyboard), answers the job's final JSON from GET /jobs/{id}. */
async function runAnalysis(page, start) {
  const accepted = page.waitForResponse((r) => r.url().includes('/identify?async=true') && r.request().method() === 'POST');
  await start();
  const res = await accepted;
  assert.equal(res.status(), 202, 'POST /identify?async=true answers 202');
  const { job } = await res.json();
  await page.waitForFunction(() => document.querySelector('[data-testid="result-material"]').textContent.trim() !== '', null, { timeout: 90000 });
  const j = await getJson(`${daemon.url}/jobs/${job}`);
  assert.equal(j.state, 'done');
  return j.result;
}

async function assertResultShown(page, result) {
  const idn = result.identification;
  assert.equal((await page.textContent('[data-testid="result-material"]')).trim(), idn.material);
  assert.equal((await page.textContent('[data-testid="result-category"]')).trim(), idn.category);
  assert.equal((await page.textContent('[data-testid="result-confidence"]')).trim(), `${Math.round(idn.confidence * 100)} %`);
  const cites = await page.$$eval('[data-testid="citations"] > li', (lis) => lis.map((li) => li.textContent));
  assert.ok(idn.citations.length > 0, 'the fake LLM cites chunks');
  assert.equal(cites.length, idn.citations.length, 'one child per citation');
  idn.citations.forEach((c, i) => assert.ok(cites[i].includes(c.document), `citation ${i} names ${c.document}: ${cites[i]}`));
  for (const key of PARAM_KEYS) {
    const dv = await page.getAttribute(`[data-testid="param-${key}"]`, 'data-value');
    const v = result.parameters[key];
    if (v === null) assert.equal(dv, '', `${key} is null`);
    else assert.equal(Number(dv), v, `param-${key} data-value ${dv} equals the JSON ${v}`);
  }
}

/** Stops every source still running in the daemon, so that a failed test leaves none behind. */
async function stopSources() {
  const { sources } = await getJson(`${daemon.url}/sources`);
  await Promise.all(sources.map((x) => fetch(`${daemon.url}/sources/${x.id}`, { method: 'DELETE' })));
}

function assertClean(watch) {
  assert.deepEqual(watch.problems(), [], 'no console error, page error, failed request or HTTP error');
}

describe('dashboard', () => {
  it('uploads a knowledge document with progress, lists it, searches it safely and deletes it', async () => {
    const { page, watch, frames, close } = await openPage();
    try {
      const name = 'zirconia-lab-notes.md';
      const md = writeDoc(name, '# Zirconia lab notes\n\nYttria-stabilised zirconia (category ceramic) has a relative permittivity of about 25 to 30 at 60 GHz; a 5 mm tile reflects strongly.\n\n'
        + 'Harmless markup that must stay text: <img src="x" onerror="window.__xss = 1"> <script>window.__xss = 2</script> [link](javascript:window.__xss=3)\n');
      await page.setInputFiles('[data-testid="kb-file-input"]', md);
      await page.waitForSelector(`#kb-progress li[data-name="${name}"][data-stage="indexed"]`, { timeout: 30000 });
      const item = page.locator('[data-testid="kb-documents"] > li', { hasText: name });
      await item.waitFor();
      const listed = (await getJson(`${daemon.url}/kb/documents`)).documents.find((d) => d.name === name);
      assert.ok(listed, 'the daemon stored the document');
      const text = await item.textContent();
      assert.match(text, new RegExp(`${listed.pages} pages?.*${listed.chunks} chunks?`));
      // progress came from /ws kb_progress, stage by stage
      const stages = frames.filter((f) => f.type === 'kb_progress' && f.document === name).map((f) => f.stage);
      for (const s of ['queued', 'parsing', 'chunking', 'embedding', 'indexing', 'indexed']) assert.ok(stages.includes(s), `kb_progress ${s} seen (${stages})`);
      const stripText = await page.textContent(`#kb-progress li[data-name="${name}"]`);
      assert.match(stripText, /parse.*chunk.*embed.*index/);

      // search: the highlighted snippet shows <mark>s, and the document's markup stays inert
      await page.fill('#search-q', 'zirconia permittivity onerror');
      await page.press('#search-q', 'Enter');
      const hit = page.locator('#search-results > li', { hasText: name }).first();
      await hit.waitFor();
      assert.ok(await hit.locator('mark').count() > 0, 'query words are marked');
      await hit.locator('summary').click();
      await page.waitForTimeout(200);
      assert.equal(await page.evaluate(() => window.__xss), undefined, 'no script from the document ran');
      assert.equal(await page.locator('#search-results img, #search-results script, #search-results a').count(), 0, 'no markup from the document survived');

      // delete: two presses (the first arms it)
      const del = item.getByRole('button', { name: `Delete ${name}` });
      await del.click();
      await del.click();
      await page.locator('[data-testid="kb-documents"] > li', { hasText: name }).waitFor({ state: 'detached' });
      assert.ok(!(await getJson(`${daemon.url}/kb/documents`)).documents.some((d) => d.name === name), 'gone from the daemon too');

      // drag and drop onto the drop zone uploads too
      await page.evaluate(() => {
        const dt = new DataTransfer();
        dt.items.add(new File(['# Dropped notes\n\nPTFE (category plastic) has a relative permittivity of 2.05 at 60 GHz.\n'], 'dropped-notes.md', { type: 'text/markdown' }));
        const dz = document.getElementById('dropzone');
        for (const type of ['dragenter', 'dragover', 'drop']) dz.dispatchEvent(new DragEvent(type, { dataTransfer: dt, bubbles: true, cancelable: true }));
      });
      await page.locator('[data-testid="kb-documents"] > li', { hasText: 'dropped-notes.md' }).waitFor();
      assert.ok((await getJson(`${daemon.url}/kb/documents`)).documents.some((d) => d.name === 'dropped-notes.md'));
      assertClean(watch);
    } finally {
      await close();
    }
  });

  it('analyses a capture: reasoning streams before the result, then material, citations and the eight parameters as the daemon said', async () => {
    const { page, watch, close } = await openPage(1920, 1080);
    try {
      const md = writeDoc('soda-lime-datasheet.md', '# Soda-lime glass datasheet\n\nSoda-lime glass (category glass): relative permittivity 6.3 to 7.0 at 60 GHz, loss tangent 0.02.\n');
      await page.setInputFiles('[data-testid="kb-file-input"]', md);
      await page.waitForSelector('#kb-progress li[data-name="soda-lime-datasheet.md"][data-stage="indexed"]', { timeout: 30000 });
      await chooseCapture(page);
      // the geometry form follows the JSON
      assert.equal(await page.isChecked('input[name="shape"][value="cylinder"]'), true);
      assert.equal(await page.inputValue('#dim-radius'), '40');

      // tokens are seen while no result is there yet
      const streamedFirst = page.waitForFunction(() => {
        const r = document.querySelector('[data-testid="reasoning"]');
        return Number(r.dataset.tokens) > 3 && document.querySelector('[data-testid="result-material"]').textContent === '' && r.textContent.length > 0;
      }, null, { timeout: 60000, polling: 'raf' });
      const result = await runAnalysis(page, () => page.click('[data-testid="start-analysis"]'));
      await streamedFirst;
      assert.equal(result.identification.backend, 'ollama');
      assert.equal(result.identification.rag, true, 'RAG is on by default');
      await assertResultShown(page, result);
      assert.match(await page.textContent('#thinking'), /Let me compare/, 'the thinking channel is shown');
      assert.equal(await page.$eval('#thinking-box', (d) => d.open), false, 'the thinking is folded once the answer comes');
      assert.match(await page.textContent('#answer'), /\[chunk \d+\]/, 'the reasoning steps cite chunks');
      // a retrieved chunk opens whole (GET /kb/chunks/{id}), cited or not
      const firstRetrieved = result.identification.retrieved[0];
      await page.click(`#retrieved button[aria-label^="Open chunk ${firstRetrieved.chunk_id} "]`);
      await page.waitForFunction(() => document.getElementById('chunk-dialog').open && document.getElementById('chunk-text').textContent.length > 20);
      assert.match(await page.textContent('#chunk-title'), new RegExp(`chunk ${firstRetrieved.chunk_id}$`));
      await page.click('#chunk-close');
      assert.match(await page.textContent('[data-testid="param-range_m"] .value'), /^0\.7\d+ m$/, 'range shows its unit');
      assert.match(await page.textContent('[data-testid="param-snr_db"] .value'), /^\d+\.\d dB$/);
      assert.match(await page.textContent('[data-testid="param-fresnel_coefficient"] .ci'), /^68 %: 0\.\d+ – 0\.\d+$/, 'with its 68 % interval');
      // the maps and the range profile were drawn, the target marked
      assert.match(await page.getAttribute('#rd-map', 'aria-label'), /target at 0\.7\d\d m/);
      assert.ok(await page.locator('#range-profile canvas').count() > 0, 'the range profile is plotted');
      const box = await page.locator('#rd-map').boundingBox();
      await page.locator('#rd-map').hover({ position: { x: box.width * 0.45, y: box.height * 0.5 } });
      assert.match(await page.textContent('#rd-map + figcaption'), /Range–Doppler: \d+\.\d\d m, -?\d+\.\d\d m\/s → -?\d+\.\d dB/, 'hovering reads out the cell');
      // the retrieved chunks are highlighted in the workflow and the document list, with ranks
      const rows = await page.locator('#retrieved tbody tr').count();
      assert.equal(rows, result.identification.retrieved.length);
      assert.ok(await page.locator('[data-testid="kb-documents"] > li.hit').count() > 0);
      assert.match(await page.textContent('[data-testid="kb-documents"] > li.hit'), /BM25 .* vector .* fact/);
      // a citation opens its chunk text and page
      const first = result.identification.citations[0];
      await page.click('[data-testid="citations"] > li:first-child button');
      await page.waitForSelector('#chunk-dialog[open]');
      assert.match(await page.textContent('#chunk-title'), new RegExp(first.document.replace(/[.]/g, '\\.')));
      assert.ok((await page.textContent('#chunk-text')).length > 20);
      await page.keyboard.press('Escape');
      await page.waitForSelector('#chunk-dialog:not([open])', { state: 'attached' });
      // every testid of the contract is there exactly once
      const ids = ['kb-file-input', 'capture-file-input', 'cfg-file-input', 'background-file-input', 'geometry-input', 'start-analysis',
        ...PARAM_KEYS.map((k) => `param-${k}`), 'result-material', 'result-category', 'result-confidence', 'citations', 'reasoning', 'kb-documents'];
      for (const id of ids) assert.equal(await page.locator(`[data-testid="${id}"]`).count(), 1, `one ${id}`);
      for (const id of ['kb-file-input', 'capture-file-input', 'cfg-file-input', 'background-file-input']) {
        assert.equal(await page.getAttribute(`[data-testid="${id}"]`, 'type'), 'file', `${id} is a file input`);
      }
      // the history lists it
      await page.locator('#history tr', { hasText: String(result.id) }).first().waitFor();
      await screenshots(page, '1920x1080');
      await page.setViewportSize({ width: 1366, height: 768 });
      await page.waitForTimeout(400);
      await screenshots(page, '1366x768');
      assertClean(watch);
    } finally {
      await close();
    }
  });

  it('compares with and without RAG in one click, and reopens an identification from the history', async () => {
    const { page, watch, close } = await openPage();
    try {
      await chooseCapture(page, 'ceramic_mug');
      await page.click('#compare');
      await page.waitForFunction(() => document.querySelector('[data-testid="compare-norag-material"]')?.textContent.trim(), null, { timeout: 90000 });
      const ragCites = await page.locator('[data-testid="compare-rag-citations"] > li').allTextContents();
      const noragCites = await page.locator('[data-testid="compare-norag-citations"] > li').allTextContents();
      assert.ok(ragCites.length > 0 && !/no citations/.test(ragCites[0]), `with RAG cites documents: ${ragCites}`);
      assert.deepEqual(noragCites, ['no citations'], 'without RAG there is nothing to cite');
      const hist = (await getJson(`${daemon.url}/identifications?limit=2`)).identifications;
      const records = await Promise.all(hist.map((h) => getJson(`${daemon.url}/identifications/${h.id}`)));
      assert.deepEqual(records.map((r) => r.result.identification.rag), [false, true], 'two identifications, with and without RAG');

      // open the RAG one from the history table
      const id = hist[1].id;
      await page.getByRole('button', { name: `Open identification ${id}` }).click();
      await page.waitForFunction((hid) => document.getElementById('result-meta').textContent.includes(`history #${hid}`), id);
      await assertResultShown(page, records[1].result);
      assertClean(watch);
    } finally {
      await close();
    }
  });

  it('works with the keyboard alone through Step 1 and Step 2, with visible focus', async () => {
    const { page, watch, close } = await openPage();
    try {
      const focused = () => page.evaluate(() => {
        const a = document.activeElement;
        return { testid: a?.dataset?.testid || '', id: a?.id || '', tag: a?.tagName || '', inCitations: !!a?.closest('[data-testid="citations"]') };
      });
      const tabTo = async (match, max = 90) => {
        for (let i = 0; i < max; i++) {
          await page.keyboard.press('Tab');
          const f = await focused();
          if (match(f)) return f;
        }
        throw new Error('Tab never reached the control');
      };
      // one listener for the whole test: Playwright turns file-chooser interception on when the
      // first listener is added, asynchronously, so adding it just before the key press races
      const choosers = [];
      page.on('filechooser', (fc) => choosers.push(fc));
      await page.evaluate(() => 0);
      const choose = async (files) => {
        const before = choosers.length;
        await page.keyboard.press('Space');
        for (let i = 0; i < 100 && choosers.length === before; i++) await page.waitForTimeout(50);
        assert.ok(choosers.length > before, 'Space on the file picker opens the file chooser');
        await choosers[choosers.length - 1].setFiles(files);
      };
      const outlined = () => page.evaluate(() => {
        const a = document.activeElement;
        const target = a.type === 'file' ? document.querySelector(`label[for="${a.id}"]`) : a;
        const s = getComputedStyle(target);
        return s.outlineStyle !== 'none' && parseFloat(s.outlineWidth) >= 2;
      });

      // Source, on the left
      await tabTo((f) => f.testid === 'capture-file-input');
      assert.ok(await outlined(), 'focus is visible on the capture picker');
      await choose(join(daemon.demo, 'objects', 'glass_bottle', 'capture.bin'));
      await tabTo((f) => f.testid === 'background-file-input');
      await choose(join(daemon.demo, 'background.bin'));
      await tabTo((f) => f.testid === 'geometry-input');
      await page.keyboard.type('{"shape": "cylinder", "radius_m": 0.035, "height_m": 0.2}');

      // Step 1: a knowledge document through its picker, then a search
      await tabTo((f) => f.testid === 'kb-file-input');
      assert.ok(await outlined(), 'focus is visible on the knowledge picker');
      await choose(writeDoc('keyboard-notes.md', '# Keyboard notes\n\nBorosilicate glass (category glass) has a relative permittivity of about 4.6 at 60 GHz.\n'));
      await page.waitForSelector('#kb-progress li[data-name="keyboard-notes.md"][data-stage="indexed"]', { timeout: 30000 });
      await page.locator('[data-testid="kb-documents"] > li', { hasText: 'keyboard-notes.md' }).waitFor();
      await tabTo((f) => f.id === 'search-q');
      await page.keyboard.type('borosilicate permittivity');
      await page.keyboard.press('Enter');
      await page.locator('#search-results > li', { hasText: 'keyboard-notes.md' }).first().waitFor();

      // Step 2: RAG stays on, Start with Enter
      await tabTo((f) => f.id === 'rag');
      assert.equal(await page.isChecked('#rag'), true);
      await tabTo((f) => f.testid === 'start-analysis');
      assert.ok(await outlined(), 'focus is visible on Start');
      const result = await runAnalysis(page, () => page.keyboard.press('Enter'));
      await assertResultShown(page, result);

      // a citation opens with Enter, closes with Enter on Close, and focus comes back
      await tabTo((f) => f.inCitations);
      await page.keyboard.press('Enter');
      await page.waitForSelector('#chunk-dialog[open]');
      assert.equal((await focused()).id, 'chunk-close', 'focus moves into the dialog');
      await page.keyboard.press('Enter');
      await page.waitForSelector('#chunk-dialog:not([open])', { state: 'attached' });
      assert.ok(await page.evaluate(() => !!document.activeElement.closest('[data-testid="citations"]')), 'focus returns to the citation');
      assertClean(watch);
    } finally {
      await close();
    }
  });

  it('measures only, loads a geometry.json into the form, and calibrates with a sphere capture', async () => {
    const { page, watch, close } = await openPage();
    try {
      await page.setInputFiles('[data-testid="capture-file-input"]', join(daemon.demo, 'objects', 'metal_bottle', 'capture.bin'));
      await page.setInputFiles('[data-testid="background-file-input"]', join(daemon.demo, 'background.bin'));
      await page.setInputFiles('#geometry-file', join(daemon.demo, 'objects', 'metal_bottle', 'geometry.json'));
      const geometry = JSON.parse(readFileSync(join(daemon.demo, 'objects', 'metal_bottle', 'geometry.json'), 'utf8'));
      await page.waitForFunction(() => document.querySelector('[data-testid="geometry-input"]').value.includes('shape'));
      assert.deepEqual(JSON.parse(await page.inputValue('[data-testid="geometry-input"]')), geometry);
      assert.equal(await page.isChecked(`input[name="shape"][value="${geometry.shape}"]`), true, 'the form follows the file');
      const accepted = page.waitForResponse((r) => r.url().includes('/analyze?async=true'));
      await page.click('#measure-only');
      const { job } = await (await accepted).json();
      await page.waitForFunction((j) => document.getElementById('params-origin').textContent.startsWith(`job ${j} ·`), job, { timeout: 60000 });
      const r = (await getJson(`${daemon.url}/jobs/${job}`)).result;
      for (const key of PARAM_KEYS) {
        const dv = await page.getAttribute(`[data-testid="param-${key}"]`, 'data-value');
        assert.equal(dv, r.parameters[key] === null ? '' : String(r.parameters[key]), key);
      }
      if (r.flags.conductor_like) assert.match(await page.textContent('#flags'), /conductor-like: yes/);
      // the flag chips explain themselves to a screen reader
      const described = await page.$$eval('#flags .flag > span[tabindex]', (chips) => chips.map((c) => document.getElementById(c.getAttribute('aria-describedby'))?.textContent || ''));
      assert.ok(described.length >= 8 && described.every((t) => t.length > 20), 'every flag has a description');

      // calibrate from the demo's sphere (63 mm), made active
      const initial = await getJson(`${daemon.url}/calibrations`);
      const before = initial.calibrations.length;
      const demoId = initial.active;
      await page.click('.calibrate summary');
      await page.setInputFiles('#sphere-file', join(daemon.demo, 'calibration', 'sphere.bin'));
      await page.fill('#cal-name', 'browser test sphere');
      await page.click('#cal-submit');
      await page.waitForFunction(() => /browser test sphere \(active\)/.test(document.getElementById('cal-select').textContent), null, { timeout: 60000 });
      const cals = await getJson(`${daemon.url}/calibrations`);
      assert.equal(cals.calibrations.length, before + 1);
      const made = cals.calibrations.find((c) => c.name === 'browser test sphere');
      assert.equal(cals.active, made.id, 'the new calibration is active');
      assert.equal(made.calibration.sphere_diameter_m, 0.063);
      await page.waitForFunction((id) => document.getElementById('hz-cal').textContent === `#${id}`, made.id, { timeout: 10000 });
      // switch back to the demo calibration with the selector
      await page.selectOption('#cal-select', String(demoId));
      await page.click('#cal-activate');
      await page.waitForFunction((id) => document.getElementById('hz-cal').textContent === `#${id}`, demoId);
      assert.equal((await getJson(`${daemon.url}/calibrations`)).active, demoId);
      assertClean(watch);
    } finally {
      await close();
    }
  });

  it('has no serious or critical axe-core violation, empty and with a result', async () => {
    const { page, watch, close } = await openPage();
    try {
      const audit = async (label) => {
        await page.addScriptTag({ path: AXE });
        const r = await page.evaluate(() => window.axe.run(document, { resultTypes: ['violations'] }));
        const bad = r.violations.filter((v) => v.impact === 'serious' || v.impact === 'critical');
        assert.deepEqual(bad.map((v) => `${v.id} (${v.impact}): ${v.help} — ${v.nodes.slice(0, 3).map((n) => n.target.join(' ')).join(', ')}`), [], `axe on the ${label} page`);
      };
      await audit('empty');
      await chooseCapture(page, 'metal_box');
      await page.fill('[data-testid="geometry-input"]', '{"shape": "box", "width_m": 0.12, "height_m": 0.08, "depth_m": 0.05}');
      await runAnalysis(page, () => page.click('[data-testid="start-analysis"]'));
      await page.fill('#search-q', 'metal reflection');
      await page.click('#search-submit');
      await page.locator('#search-results > li').first().waitFor();
      await audit('filled');
      const dupes = await page.evaluate(() => {
        const seen = new Map();
        for (const e of document.querySelectorAll('[id]')) seen.set(e.id, (seen.get(e.id) || 0) + 1);
        return [...seen].filter(([, n]) => n > 1).map(([id]) => id);
      });
      assert.deepEqual(dupes, [], 'ids are unique');
      const unlabelled = await page.evaluate(() => [...document.querySelectorAll('input, select, textarea, button')]
        .filter((e) => e.type !== 'hidden' && !(e.labels && e.labels.length) && !e.getAttribute('aria-label') && !e.getAttribute('aria-labelledby') && !(e.tagName === 'BUTTON' && e.textContent.trim()))
        .map((e) => e.id || e.outerHTML.slice(0, 80)));
      assert.deepEqual(unlabelled, [], 'every control has a label');
      assertClean(watch);
    } finally {
      await close();
    }
  });

  it('shows API errors in words next to the control that caused them', async () => {
    const { page, watch, close } = await openPage();
    watch.allow(/HTTP 4\d\d: POST .*\/identify\?async=true/);
    watch.allow(/HTTP 415: POST .*\/kb\/documents/);
    watch.allow(/Failed to load resource: the server responded with a status of (400|415) /);
    try {
      // no capture chosen: said before anything is sent
      await page.click('[data-testid="start-analysis"]');
      assert.match(await page.textContent('#start-error'), /Choose a capture file first/);
      // invalid geometry JSON: said under the textarea
      await page.fill('[data-testid="geometry-input"]', '{"shape": "cone"}');
      assert.match(await page.textContent('#geometry-error'), /shape.*sphere, cylinder, plate, box/);
      // the daemon refuses a geometry it cannot use: its message appears beside Start
      await page.setInputFiles('[data-testid="capture-file-input"]', join(daemon.demo, 'objects', 'glass_cup', 'capture.bin'));
      await page.fill('[data-testid="geometry-input"]', '{"shape": "sphere", "radius_m": 50}');
      await page.click('[data-testid="start-analysis"]');
      await page.waitForFunction(() => document.getElementById('start-error').textContent.length > 0);
      assert.match(await page.textContent('#start-error'), /geometry/i);
      assert.equal(await page.isEnabled('[data-testid="start-analysis"]'), true, 'busy state ends');
      // a document the daemon cannot read
      await page.setInputFiles('[data-testid="kb-file-input"]', { name: 'photo.pdf', mimeType: 'application/pdf', buffer: Buffer.from('not a pdf at all') });
      await page.waitForFunction(() => document.getElementById('kb-upload-error').textContent.length > 0, null, { timeout: 20000 });
      assert.match(await page.textContent('#kb-upload-error'), /photo\.pdf/);
      assert.equal(await page.getAttribute('#kb-progress li[data-name="photo.pdf"]', 'data-stage'), 'failed');
      assertClean(watch);
    } finally {
      await close();
    }
  });

  it('asks for the token of a daemon that has one, and works after signing in', async () => {
    const token = 'browser-test-token-0123456789';
    const tokenFile = writeDoc('token.txt', `${token}\n`);
    const guarded = await startDaemon(join(tmp.path, 'data-token'), { demo: false, tokenFile });
    const context = await browser.newContext({ viewport: { width: 1366, height: 768 } });
    const page = await context.newPage();
    const watch = watchPage(page);
    try {
      await page.goto(`${guarded.url}/`);
      await page.waitForSelector('#login:not([hidden])');
      assert.equal(await page.evaluate(() => document.activeElement.id), 'login-token', 'the token field has the focus');
      await page.keyboard.type('not-the-right-token-at-all');
      await page.keyboard.press('Enter');
      await page.waitForFunction(() => document.getElementById('login-error').textContent.length > 0);
      assert.match(await page.textContent('#login-error'), /wrong token/);
      watch.clear();   // the 401s and refused WebSocket attempts so far were the point
      await page.fill('#login-token', token);
      await page.keyboard.press('Enter');
      await page.waitForSelector('#login', { state: 'hidden' });
      await page.waitForSelector('#ws-state[data-state="open"]', { timeout: 20000 });
      await page.waitForFunction(() => document.querySelectorAll('[data-testid="kb-documents"] > li').length > 0);
      assert.match(await page.textContent('#hz-kb'), /\d+ docs/);
      const left = watch.problems().filter((p) => !/WebSocket connection to|status of 401|HTTP 401/.test(p));
      assert.deepEqual(left, [], 'nothing else failed');
    } finally {
      await context.close();
      await stop(guarded.child);
    }
  });

  it('a replay source updates the parameters live', async () => {
    const { page, watch, frames, close } = await openPage();
    try {
      await page.check('[data-testid="source-kind-live"]');
      assert.equal(await page.isVisible('#source-form'), false, 'the upload form gives way to the live view');
      // the demo objects come from /healthz (demo), their paths on the daemon's host
      await page.waitForFunction(() => document.getElementById('live-demo-object').options.length >= 7);
      await page.selectOption('#live-demo-object', 'glass_cup');
      assert.equal(await page.inputValue('[data-testid="live-capture"]'), join(daemon.demo, 'objects', 'glass_cup', 'capture.bin'));
      assert.equal(await page.inputValue('#live-background'), join(daemon.demo, 'background.bin'));
      await page.fill('[data-testid="live-speed"]', '4');
      assert.equal(await page.isChecked('[data-testid="live-loop"]'), true, 'looping by default');
      const posted = page.waitForResponse((r) => new URL(r.url()).pathname === '/sources' && r.request().method() === 'POST');
      await page.click('[data-testid="live-start"]');
      const res = await posted;
      assert.equal(res.status(), 201);
      const { id } = await res.json();
      const spec = (await getJson(`${daemon.url}/sources/${id}`)).spec;
      assert.deepEqual([spec.type, spec.speed, spec.loop], ['replay', 4, true]);
      assert.equal(spec.background, join(daemon.demo, 'background.bin'));
      assert.equal(spec.geometry.shape, 'cylinder', 'the demo object\'s geometry goes along');
      await page.waitForSelector('[data-testid="live-state"][data-state="streaming"]', { timeout: 20000 });

      // what is shown: the frame number and the eight values of one parameters message, together
      const shown = () => page.evaluate((keys) => ({
        frame: Number(document.querySelector('[data-testid="live-frame"]').dataset.frame || NaN),
        values: Object.fromEntries(keys.map((k) => [k, document.querySelector(`[data-testid="param-${k}"]`).dataset.value])),
      }), PARAM_KEYS);
      await page.waitForFunction(() => document.querySelector('[data-testid="live-frame"]').dataset.frame !== '', null, { timeout: 20000 });
      const first = await shown();
      await page.waitForFunction((f) => Number(document.querySelector('[data-testid="live-frame"]').dataset.frame) >= f + 8, first.frame, { timeout: 20000 });
      await page.waitForFunction(({ keys, values }) => keys.some((k) => document.querySelector(`[data-testid="param-${k}"]`).dataset.value !== values[k]),
        { keys: PARAM_KEYS, values: first.values }, { timeout: 20000 });
      const later = await shown();
      assert.ok(later.frame > first.frame, `the frame number moves on (${first.frame} → ${later.frame})`);
      // the tiles carry exactly the numbers of that frame's parameters message
      const msg = frames.find((f) => f.type === 'parameters' && f.source === id && f.frame === later.frame);
      assert.ok(msg, `a parameters message for frame ${later.frame} came on /ws`);
      for (const k of PARAM_KEYS) assert.equal(later.values[k], msg.parameters[k] === null ? '' : String(msg.parameters[k]), `param-${k} of frame ${later.frame}`);
      assert.match(await page.textContent('#params-origin'), new RegExp(`live ${id} · frame \\d+`));

      // the counters follow source_status: frames increasing, no loss
      const counter = (k) => page.getAttribute(`[data-testid="counter-${k}"]`, 'data-value').then(Number);
      await page.waitForFunction(() => Number(document.querySelector('[data-testid="counter-frames"]').dataset.value) > 0, null, { timeout: 10000 });
      const framesBefore = await counter('frames');
      await page.waitForFunction((n) => Number(document.querySelector('[data-testid="counter-frames"]').dataset.value) > n, framesBefore, { timeout: 10000 });
      for (const k of ['lost_packets', 'frames_with_loss', 'out_of_order', 'duplicates']) assert.equal(await counter(k), 0, `${k} is 0`);
      assert.ok(await counter('fps') > 0, 'fps shown');
      assert.equal(await page.getAttribute('[data-testid="live-strip"]', 'data-lossy'), '0', 'no frame marked with loss');
      assert.ok(await page.locator('[data-testid="live-strip"] span').count() > 8, 'the recent frames are drawn');
      assert.equal(await page.isVisible('[data-testid="live-loss"]'), false);
      // the maps and the range profile come from the source's maps messages
      await page.waitForFunction(() => /target at \d\.\d{3} m/.test(document.getElementById('rd-map').getAttribute('aria-label')), null, { timeout: 10000 });
      assert.ok(await page.locator('#range-profile canvas').count() > 0, 'the range profile is plotted');
      await liveScreenshots(page);
      // the live view passes axe too (no serious or critical violation)
      await page.addScriptTag({ path: AXE });
      const axe = await page.evaluate(() => window.axe.run(document, { resultTypes: ['violations'] }));
      assert.deepEqual(axe.violations.filter((v) => v.impact === 'serious' || v.impact === 'critical')
        .map((v) => `${v.id}: ${v.help} — ${v.nodes.slice(0, 3).map((n) => n.target.join(' ')).join(', ')}`), [], 'axe on the live view');

      // stop it from the page
      await page.click('[data-testid="live-stop"]');
      await page.waitForSelector('[data-testid="live-state"][data-state="stopped"]', { timeout: 15000 });
      assert.equal(await page.isDisabled('[data-testid="live-stop"]'), true, 'nothing left to stop');
      assert.ok(!(await getJson(`${daemon.url}/sources`)).sources.some((x) => x.id === id), 'the daemon no longer runs it');
      assert.ok(frames.some((f) => f.type === 'source_status' && f.source === id && f.state === 'stopped'), 'the final source_status came');
      assertClean(watch);
    } finally {
      await close();
      await stopSources();
    }
  });

  it('a replay of a capture that does not exist shows the daemon\'s error, and the page carries on', async () => {
    const { page, watch, close } = await openPage();
    watch.allow(/HTTP 404: POST .*\/sources$/);
    watch.allow(/Failed to load resource: the server responded with a status of 404 /);
    try {
      const before = (await getJson(`${daemon.url}/sources`)).sources.length;
      await page.check('[data-testid="source-kind-live"]');
      await page.waitForFunction(() => document.getElementById('live-demo-object').options.length >= 7);
      const missing = join(tmp.path, 'no-such-folder', 'capture.bin');
      await page.fill('[data-testid="live-capture"]', missing);
      await page.click('[data-testid="live-start"]');
      await page.waitForFunction(() => document.querySelector('[data-testid="live-error"]').textContent.length > 0, null, { timeout: 15000 });
      const text = await page.textContent('[data-testid="live-error"]');
      assert.ok(text.includes(missing) && /no such capture/.test(text), `the daemon's message in words: ${text}`);
      assert.equal(await page.isEnabled('[data-testid="live-start"]'), true, 'busy state ends');
      assert.equal((await getJson(`${daemon.url}/sources`)).sources.length, before, 'no source was made');
      assert.equal(await page.getAttribute('[data-testid="live-state"]', 'data-state'), 'none');
      // nothing broke: back to Upload, the form is there and a measurement runs
      await page.check('[data-testid="source-kind-upload"]');
      assert.equal(await page.isVisible('#source-form'), true);
      await chooseCapture(page, 'glass_cup');
      const accepted = page.waitForResponse((r) => r.url().includes('/analyze?async=true'));
      await page.click('#measure-only');
      const { job } = await (await accepted).json();
      await page.waitForFunction((j) => document.getElementById('params-origin').textContent.startsWith(`job ${j} ·`), job, { timeout: 60000 });
      assertClean(watch);
    } finally {
      await close();
    }
  });

  it('reconnects its WebSocket by itself after the daemon restarts on the same port', async () => {
    const { page, watch, close } = await openPage();
    // while the daemon is away the browser reports the refused WebSocket attempts; nothing else may fail
    watch.allow(/WebSocket connection to 'ws:\/\/127\.0\.0\.1:\d+\/ws' failed/);
    watch.allow(/request failed: GET ws:/);
    try {
      assert.equal(await page.getAttribute('#ws-state', 'data-connects'), '1');
      const port = daemon.port;
      await stop(daemon.child);
      await page.waitForSelector('#ws-state[data-state="reconnecting"]', { timeout: 15000 });
      daemon = await startDaemon(dataDir, { llmUrl: llm.url, port });
      await page.waitForSelector('#ws-state[data-state="open"][data-connects="2"]', { timeout: 30000 });
      // the page works on the new connection: a new job's events reach it
      await chooseCapture(page, 'plastic_bottle');
      const result = await runAnalysis(page, () => page.click('[data-testid="start-analysis"]'));
      await assertResultShown(page, result);
      assertClean(watch);
    } finally {
      await close();
    }
  });
});

/** The live view at 1366×768: the whole page and the left panel. */
async function liveScreenshots(page) {
  await page.evaluate(() => { document.activeElement?.blur(); window.scrollTo(0, 0); });
  for (const [name, fn] of [['dashboard-live-1366x768', (path) => page.screenshot({ path, fullPage: true })],
    ['panel-live-1366x768', (path) => page.locator('main > .panel').nth(0).screenshot({ path })]]) {
    const file = join(ARTIFACTS, `${name}.png`);
    await fn(file);
    assert.ok(readFileSync(file).length > 10000, `${file} written`);
    if (DOCS_SHOTS && DOCS_NAMES.includes(name)) {
      mkdirSync(DOCS_SHOTS, { recursive: true });
      copyFileSync(file, join(DOCS_SHOTS, `${name}.png`));
    }
  }
}

async function screenshots(page, size) {
  // unfold the model's thinking so that the pictures show it
  await page.evaluate(() => { document.activeElement?.blur(); window.scrollTo(0, 0); document.getElementById('thinking-box').open = true; });
  await page.waitForTimeout(100);
  const shot = async (name, fn) => {
    const file = join(ARTIFACTS, `${name}-${size}.png`);
    await fn(file);
    if (DOCS_SHOTS && DOCS_NAMES.includes(`${name}-${size}`)) {
      mkdirSync(DOCS_SHOTS, { recursive: true });
      copyFileSync(file, join(DOCS_SHOTS, `${name}-${size}.png`));
    }
    assert.ok(readFileSync(file).length > 10000, `${file} written`);
  };
  await shot('dashboard', (path) => page.screenshot({ path }));
  await shot('dashboard-full', (path) => page.screenshot({ path, fullPage: true }));
  await shot('panel-measurement', (path) => page.locator('main > .panel').nth(0).screenshot({ path }));
  await shot('panel-knowledge-analysis', (path) => page.locator('main > .panel').nth(1).screenshot({ path }));
}
