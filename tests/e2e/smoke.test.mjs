// Self-test of the PNG decoder and blank-screen judgement used by dashboard.test.mjs, so a
// broken helper cannot make the end-to-end test pass vacuously.
import assert from "node:assert/strict";
import test from "node:test";
import zlib from "node:zlib";

import { decodePng, imageStats } from "./run.mjs";

function crc32(buf) {
  let c, crc = 0xffffffff;
  for (let n = 0; n < buf.length; n++) {
    c = (crc ^ buf[n]) & 0xff;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    crc = (crc >>> 8) ^ c;
  }
  return (crc ^ 0xffffffff) >>> 0;
}

function chunk(type, data) {
  const len = Buffer.alloc(4);
  len.writeUInt32BE(data.length);
  const body = Buffer.concat([Buffer.from(type, "ascii"), data]);
  const crc = Buffer.alloc(4);
  crc.writeUInt32BE(crc32(body));
  return Buffer.concat([len, body, crc]);
}

/** An RGB PNG whose pixel (x, y) is colour(x, y), rows written with filter `filter`. */
function makePng(width, height, colour, filter = 0) {
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(width, 0);
  ihdr.writeUInt32BE(height, 4);
  ihdr[8] = 8;
  ihdr[9] = 2;
  const rows = [];
  for (let y = 0; y < height; y++) {
    const row = Buffer.alloc(1 + width * 3);
    row[0] = filter;
    for (let x = 0; x < width; x++) {
      const [r, g, b] = colour(x, y);
      const o = 1 + x * 3;
      // filter 1 (Sub): store the difference to the pixel on the left
      const [lr, lg, lb] = filter === 1 && x > 0 ? colour(x - 1, y) : [0, 0, 0];
      row[o] = (r - lr) & 0xff;
      row[o + 1] = (g - lg) & 0xff;
      row[o + 2] = (b - lb) & 0xff;
    }
    rows.push(row);
  }
  const sig = Buffer.from("89504e470d0a1a0a", "hex");
  return Buffer.concat([sig, chunk("IHDR", ihdr), chunk("IDAT", zlib.deflateSync(Buffer.concat(rows))), chunk("IEND", Buffer.alloc(0))]);
}

test("a uniform image is judged blank", () => {
  const stats = imageStats(makePng(40, 30, () => [27, 27, 27]));
  assert.equal(stats.dominantFraction, 1);
  assert.equal(stats.distinctColours, 1);
});

test("a varied image decodes with the right pixels (Sub filter)", () => {
  const colour = (x, y) => [(x * 6) & 0xff, (y * 8) & 0xff, ((x + y) * 3) & 0xff];
  const png = makePng(40, 30, colour, 1);
  const { pixels, width } = decodePng(png);
  const at = (x, y) => Array.from(pixels.subarray((y * width + x) * 4, (y * width + x) * 4 + 3));
  assert.deepEqual(at(7, 5), colour(7, 5));
  assert.deepEqual(at(39, 29), colour(39, 29));
  const stats = imageStats(png);
  assert.ok(stats.dominantFraction < 0.1, JSON.stringify(stats));
  assert.ok(stats.distinctColours > 50, JSON.stringify(stats));
});
