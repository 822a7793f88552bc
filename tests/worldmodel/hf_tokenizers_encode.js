// Encodes texts with Hugging Face tokenizers (the official Rust library via its Node.js
// binding, npm package "tokenizers"): the reference the C++ BPE is compared with.
// argv: tokenizer.json, a JSON file holding an array of strings. Prints an array of id arrays.
const { Tokenizer } = require('tokenizers');
(async () => {
  const tok = Tokenizer.fromFile(process.argv[2]);
  const texts = JSON.parse(require('fs').readFileSync(process.argv[3], 'utf8'));
  const out = [];
  for (const t of texts) { const e = await tok.encode(t, null, { addSpecialTokens: false }); out.push(e.getIds()); }
  console.log(JSON.stringify(out));
})();
