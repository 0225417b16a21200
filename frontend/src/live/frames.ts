// Messages of `WS /api/ws/live` (docs/live.md): a JSON `hello`, then per frame a JSON header and
// one binary message per image it lists ("name\n" + JPEG). Pure: no DOM, so tests feed bytes.
import type { LiveFrameHeader, LiveHello, LiveImageName } from "../api/types";

const NAMES: readonly LiveImageName[] = ["left", "right", "disparity"];

/** One text message of the stream, or null when it is neither a hello nor a frame header. */
export function parseLiveText(text: string): LiveHello | LiveFrameHeader | null {
  let message: unknown;
  try {
    message = JSON.parse(text);
  } catch {
    return null;
  }
  if (!message || typeof message !== "object") return null;
  const type = (message as { type?: unknown }).type;
  if (type === "hello") return message as LiveHello;
  if (type !== "frame") return null;
  const header = message as LiveFrameHeader;
  if (!Array.isArray(header.images) || !header.images.every((n) => NAMES.includes(n))) return null;
  if (typeof header.seq !== "number") return null;
  return header;
}

/** An image message: its name and the JPEG bytes (a view of `data`, not a copy). */
export interface ImagePart {
  name: LiveImageName;
  jpeg: Uint8Array;
}

/** Split a binary message at its first newline; null when it is not a known image name. */
export function parseImage(data: ArrayBuffer): ImagePart | null {
  const bytes = new Uint8Array(data);
  const newline = bytes.indexOf(10);
  if (newline <= 0 || newline > 32) return null;
  const name = new TextDecoder().decode(bytes.subarray(0, newline)) as LiveImageName;
  if (!NAMES.includes(name)) return null;
  return { name, jpeg: bytes.subarray(newline + 1) };
}

/** A header with all its images. */
export interface LiveFrame {
  header: LiveFrameHeader;
  images: Partial<Record<LiveImageName, Uint8Array>>;
}

/**
 * Puts a header and its images together. A new header before the images of the last one are
 * complete abandons that frame (counted in `incomplete`); an image with no header is ignored.
 */
export class FrameAssembler {
  private header: LiveFrameHeader | null = null;
  private images: Partial<Record<LiveImageName, Uint8Array>> = {};
  incomplete = 0;

  /** A header arrived; a frame without images is complete at once (returned). */
  addHeader(header: LiveFrameHeader): LiveFrame | null {
    if (this.header !== null) this.incomplete += 1;
    this.header = header;
    this.images = {};
    return this.complete();
  }

  /** An image arrived; the whole frame when it was the last one missing. */
  addImage(part: ImagePart): LiveFrame | null {
    if (this.header === null || !this.header.images.includes(part.name)) return null;
    this.images[part.name] = part.jpeg;
    return this.complete();
  }

  private complete(): LiveFrame | null {
    const header = this.header;
    if (header === null || !header.images.every((n) => this.images[n] !== undefined)) return null;
    const frame = { header, images: this.images };
    this.header = null;
    this.images = {};
    return frame;
  }
}

/** Frames shown per second in the browser, over the last `windowMs`. */
export class RateMeter {
  private readonly windowMs: number;
  private readonly times: number[] = [];
  count = 0;

  constructor(windowMs = 5000) {
    this.windowMs = windowMs;
  }

  tick(nowMs: number): void {
    this.count += 1;
    this.times.push(nowMs);
    this.trim(nowMs);
  }

  /** Events per second; 0 with fewer than two events in the window. */
  rate(nowMs: number): number {
    this.trim(nowMs);
    const first = this.times[0];
    const last = this.times[this.times.length - 1];
    if (this.times.length < 2 || first === undefined || last === undefined) return 0;
    const span = Math.max(nowMs - first, last - first);
    return span > 0 ? ((this.times.length - 1) * 1000) / span : 0;
  }

  private trim(nowMs: number): void {
    while (this.times.length && (this.times[0] ?? 0) < nowMs - this.windowMs) this.times.shift();
  }
}
