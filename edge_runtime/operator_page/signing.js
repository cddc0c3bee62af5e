// Operator frames signed in the browser, byte for byte as drivers/operator.py signs them:
//   version u8 | kind u8 | id_len u8 | robot id | session u32 | seq u64 | t_us u64 |
//   payload_len u32 | payload | tag: HMAC-SHA256(key, "nerfoot/operator/1" || all before)[:16]
// little-endian, seq the wall clock in microseconds, strictly increasing. The key is imported
// as a non-extractable WebCrypto key and the typed text dropped: it never leaves this tab,
// is never stored, and is gone when the tab closes. WebCrypto exists only in a secure
// context: https, or http on 127.0.0.1 / localhost (an SSH tunnel).
"use strict";

const OPERATOR_DOMAIN = new TextEncoder().encode("nerfoot/operator/1");
const OPERATOR_KIND = { goal: 1, clear: 3 };
const TAG_BYTES = 16;

class OperatorSigner {
  constructor(key) {
    this.key = key;
    this.session = crypto.getRandomValues(new Uint32Array(1))[0] || 1;
    this.lastSeq = 0n;
  }

  static async fromHex(hex) {
    const text = hex.trim();
    if (!/^[0-9a-fA-F]{64}$/.test(text)) throw new Error("an operator key is 64 hex digits");
    const raw = new Uint8Array(text.match(/../g).map((pair) => parseInt(pair, 16)));
    const key = await crypto.subtle.importKey("raw", raw, { name: "HMAC", hash: "SHA-256" }, false, ["sign"]);
    raw.fill(0);
    return new OperatorSigner(key);
  }

  nextSeq() {
    const now = BigInt(Date.now()) * 1000n;
    this.lastSeq = now > this.lastSeq ? now : this.lastSeq + 1n;
    return this.lastSeq;
  }

  async sign(robot, kind, payload = new Uint8Array(0)) {
    const id = new TextEncoder().encode(robot);
    const fixed = 3 + id.length;
    const body = new Uint8Array(fixed + 24 + payload.length);
    const view = new DataView(body.buffer);
    body.set([1, OPERATOR_KIND[kind], id.length]);
    body.set(id, 3);
    view.setUint32(fixed, this.session, true);
    view.setBigUint64(fixed + 4, this.nextSeq(), true);
    view.setBigUint64(fixed + 12, BigInt(Date.now()) * 1000n, true);
    view.setUint32(fixed + 20, payload.length, true);
    body.set(payload, fixed + 24);
    const signed = new Uint8Array(OPERATOR_DOMAIN.length + body.length);
    signed.set(OPERATOR_DOMAIN);
    signed.set(body, OPERATOR_DOMAIN.length);
    const tag = new Uint8Array(await crypto.subtle.sign("HMAC", this.key, signed));
    const frame = new Uint8Array(body.length + TAG_BYTES);
    frame.set(body);
    frame.set(tag.subarray(0, TAG_BYTES), body.length);
    return frame;
  }

  goal(robot, camera, x, y) {
    const json = JSON.stringify({ camera, waypoints: [[x, y]] });
    return this.sign(robot, "goal", new TextEncoder().encode(json));
  }
}
