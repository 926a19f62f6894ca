// Copies the dashboard's libraries from node_modules into vendor/ (run from web/: `npm ci && npm run vendor`).
// Each library gets its own folder with its licence beside it; the sourceMappingURL comments are
// dropped because the .map files are not shipped (a browser with dev tools open would ask for them).
import { copyFileSync, mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const web = join(dirname(fileURLToPath(import.meta.url)), '..');
const files = {
  uplot: ['dist/uPlot.esm.js', 'dist/uPlot.min.css', 'LICENSE'],
  dompurify: ['dist/purify.es.mjs', 'LICENSE', 'LICENSE-MPL'],
  marked: ['lib/marked.esm.js', 'LICENSE.md'],
};
for (const [pkg, list] of Object.entries(files)) {
  const out = join(web, 'vendor', pkg);
  mkdirSync(out, { recursive: true });
  for (const f of list) {
    const src = join(web, 'node_modules', pkg, f);
    const dst = join(out, f.split('/').pop());
    if (/\.(m?js|css)$/.test(f)) {
      const text = readFileSync(src, 'utf8').replace(/\n\/[/*]# sourceMappingURL=\S+( \*\/)?\s*$/, '\n');
      writeFileSync(dst, text);
    } else {
      copyFileSync(src, dst);
    }
  }
  const version = JSON.parse(readFileSync(join(web, 'node_modules', pkg, 'package.json'), 'utf8')).version;
  console.log(`vendor/${pkg}: ${pkg}@${version}`);
}
