// Independent MCAP check with Foxglove's @mcap/core: prints a JSON summary of the records, or
// exits 1 with a message when the file is invalid or incomplete.
const fs = require("fs");
const { McapStreamReader } = require("@mcap/core");

const reader = new McapStreamReader({ validateCrcs: true });
reader.append(fs.readFileSync(process.argv[2]));
const out = { header: null, schemas: [], channels: [], messages: {}, dataEnd: false, footer: false };
const topicOf = {};
for (;;) {
  let rec;
  try {
    rec = reader.nextRecord();
  } catch (e) {
    console.error("invalid: " + e.message);
    process.exit(1);
  }
  if (!rec) break;
  if (rec.type === "Header") out.header = { profile: rec.profile, library: rec.library };
  else if (rec.type === "Schema") out.schemas.push({ id: rec.id, name: rec.name, encoding: rec.encoding, bytes: rec.data.length });
  else if (rec.type === "Channel") {
    out.channels.push({ id: rec.id, topic: rec.topic, messageEncoding: rec.messageEncoding, schemaId: rec.schemaId });
    topicOf[rec.id] = rec.topic;
  } else if (rec.type === "Message") {
    const t = topicOf[rec.channelId];
    out.messages[t] = (out.messages[t] || 0) + 1;
  } else if (rec.type === "DataEnd") out.dataEnd = true;
  else if (rec.type === "Footer") out.footer = true;
}
if (!reader.done()) {
  console.error("invalid: the file ends before its footer and closing magic");
  process.exit(1);
}
console.log(JSON.stringify(out));
