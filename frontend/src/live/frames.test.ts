import { describe, expect, it } from "vitest";
import type { LiveFrameHeader } from "../api/types";
import { FrameAssembler, parseImage, parseLiveText, RateMeter } from "./frames";

function header(seq: number, images: LiveFrameHeader["images"] = ["left", "right", "disparity"]): LiveFrameHeader {
  return {
    type: "frame", seq, index: seq, images, time: 1, sent_at: 1.1, t_left: 1, t_right: 1, skew_ms: 0,
    verge_steps: [0, 0], rectified: true,
    calibration: { how: "exact", version_ids: [1], verge_steps: 0, key: "v1", medium: "water", warnings: [] },
    search: { min_px: 16, num: 64 }, scale: null, cloud_points: null, stage_ms: { disparity: 50 },
    total_ms: 60, fps: 4, dropped: 0, warnings: [], error: null,
    client: { sent: seq, missed: 0, skipped: 0 },
  } as LiveFrameHeader;
}

function image(name: string, bytes: number[]): ArrayBuffer {
  const encoded = new TextEncoder().encode(`${name}\n`);
  const out = new Uint8Array(encoded.length + bytes.length);
  out.set(encoded);
  out.set(bytes, encoded.length);
  return out.buffer;
}

describe("parseLiveText", () => {
  it("knows the hello and frame headers", () => {
    expect(parseLiveText('{"type": "hello", "options": {}, "status": {"state": "running"}}')?.type).toBe("hello");
    expect(parseLiveText(JSON.stringify(header(3)))?.type).toBe("frame");
  });

  it("refuses what is not a message of the stream", () => {
    expect(parseLiveText("not json")).toBeNull();
    expect(parseLiveText("42")).toBeNull();
    expect(parseLiveText('{"type": "sample"}')).toBeNull();
    expect(parseLiveText(JSON.stringify({ ...header(1), images: ["left", "cloud"] }))).toBeNull();
    expect(parseLiveText(JSON.stringify({ ...header(1), seq: "1" }))).toBeNull();
  });
});

describe("parseImage", () => {
  it("splits at the first newline: a JPEG may hold newlines of its own", () => {
    const part = parseImage(image("disparity", [0xff, 0xd8, 10, 10, 0xff, 0xd9]));
    expect(part?.name).toBe("disparity");
    expect(Array.from(part?.jpeg ?? [])).toEqual([0xff, 0xd8, 10, 10, 0xff, 0xd9]);
  });

  it("refuses unknown names and messages without a name", () => {
    expect(parseImage(image("cloud", [1]))).toBeNull();
    expect(parseImage(new Uint8Array([0xff, 0xd8]).buffer)).toBeNull();
    expect(parseImage(new Uint8Array([10, 0xff]).buffer)).toBeNull();
  });
});

describe("FrameAssembler", () => {
  it("gives the frame when its last image arrives", () => {
    const a = new FrameAssembler();
    expect(a.addHeader(header(1))).toBeNull();
    expect(a.addImage(parseImage(image("left", [1]))!)).toBeNull();
    expect(a.addImage(parseImage(image("right", [2]))!)).toBeNull();
    const frame = a.addImage(parseImage(image("disparity", [3]))!);
    expect(frame?.header.seq).toBe(1);
    expect(Object.keys(frame?.images ?? {}).sort()).toEqual(["disparity", "left", "right"]);
  });

  it("abandons a frame cut short by a newer header, and ignores strays", () => {
    const a = new FrameAssembler();
    expect(a.addImage(parseImage(image("left", [1]))!)).toBeNull(); // no header yet
    a.addHeader(header(1, ["left", "right"]));
    a.addImage(parseImage(image("left", [1]))!);
    a.addHeader(header(2, ["left", "right"]));
    expect(a.incomplete).toBe(1);
    expect(a.addImage(parseImage(image("disparity", [9]))!)).toBeNull(); // not listed
    a.addImage(parseImage(image("left", [4]))!);
    expect(a.addImage(parseImage(image("right", [5]))!)?.header.seq).toBe(2);
  });

  it("completes a header that lists no image at once", () => {
    expect(new FrameAssembler().addHeader(header(7, []))?.header.seq).toBe(7);
  });
});

describe("RateMeter", () => {
  it("counts events per second over its window", () => {
    const m = new RateMeter(5000);
    expect(m.rate(0)).toBe(0);
    for (let t = 0; t <= 2000; t += 250) m.tick(t); // 9 events, 4 per second
    expect(m.rate(2000)).toBeCloseTo(4, 5);
    expect(m.count).toBe(9);
  });

  it("falls to zero when the events stop", () => {
    const m = new RateMeter(1000);
    m.tick(0);
    m.tick(100);
    expect(m.rate(500)).toBeCloseTo(2, 5); // 1 interval over the 500 ms since the first
    expect(m.rate(5000)).toBe(0);
  });
});
