// Untrusted text (LLM output, document chunks, search snippets) becomes HTML only through
// DOMPurify; Markdown through marked first.
import DOMPurify from '../vendor/dompurify/purify.es.mjs';
import { marked } from '../vendor/marked/marked.esm.js';

marked.setOptions({ gfm: true, breaks: false });

const MD_TAGS = ['p', 'br', 'strong', 'em', 'b', 'i', 'code', 'pre', 'ul', 'ol', 'li', 'blockquote',
  'table', 'thead', 'tbody', 'tr', 'th', 'td', 'h1', 'h2', 'h3', 'h4', 'h5', 'h6', 'hr', 'del', 'sub', 'sup', 'span', 'mark'];

/** Markdown → sanitised HTML (no links, images, styles or scripts survive). */
export function markdownToHtml(text) {
  const html = marked.parse(String(text ?? ''), { async: false });
  return DOMPurify.sanitize(html, { ALLOWED_TAGS: MD_TAGS, ALLOWED_ATTR: ['class'] });
}

export function setMarkdown(el, text) {
  el.innerHTML = markdownToHtml(text);
}

/** A search snippet whose query words come as **bold**: escaped text with <mark>s, nothing else. */
export function snippetToHtml(snippet) {
  const escaped = String(snippet ?? '').replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c]));
  const marked_ = escaped.replace(/\*\*(.+?)\*\*/g, '<mark>$1</mark>');
  return DOMPurify.sanitize(marked_, { ALLOWED_TAGS: ['mark'], ALLOWED_ATTR: [] });
}

/** Makes "[chunk 32]" references visible as small tags (after sanitising). */
export function highlightChunkRefs(el) {
  const walker = document.createTreeWalker(el, NodeFilter.SHOW_TEXT);
  const hits = [];
  for (let n = walker.nextNode(); n; n = walker.nextNode()) if (/\[chunk \d+\]/.test(n.nodeValue)) hits.push(n);
  for (const n of hits) {
    const frag = document.createDocumentFragment();
    const parts = n.nodeValue.split(/(\[chunk \d+\])/);
    for (const part of parts) {
      if (/^\[chunk \d+\]$/.test(part)) {
        const s = document.createElement('span');
        s.className = 'cite-ref';
        s.textContent = part;
        frag.append(s);
      } else if (part) {
        frag.append(document.createTextNode(part));
      }
    }
    n.replaceWith(frag);
  }
}
