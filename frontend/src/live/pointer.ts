// Where a click on a live image lands in the image: the page draws each image scaled into its
// box (CSS `object-fit: contain`, letterboxed), so a CSS offset is first placed in the drawn
// content, then scaled to the pixels of the frame the server measures (pixel centres at
// integers, origin at the centre of the top-left pixel, as OpenCV and docs/live.md have them).

export interface Size {
  width: number;
  height: number;
}

export interface Point {
  x: number;
  y: number;
}

/** The rectangle (CSS px, relative to the box) an image of `natural` size fills when drawn
 * with `object-fit: contain` into `box`. */
export function containedRect(box: Size, natural: Size): Point & Size {
  const scale = Math.min(box.width / natural.width, box.height / natural.height);
  const width = natural.width * scale;
  const height = natural.height * scale;
  return { x: (box.width - width) / 2, y: (box.height - height) / 2, width, height };
}

function usable(size: Size): boolean {
  return size.width > 0 && size.height > 0 && Number.isFinite(size.width) && Number.isFinite(size.height);
}

/**
 * The pixel of a `frame`-sized image under CSS offset `offset` of an element of size `box`
 * that shows an image of `natural` size (default: the frame's own size) contained.
 *
 * @returns the pixel (fractional; -0.5 is the left edge of the first column), or null when the
 * offset is in the letterbox bars or a size is unknown (the image has not loaded).
 */
export function cssToPixel(offset: Point, box: Size, natural: Size, frame: Size = natural): Point | null {
  if (!usable(box) || !usable(natural) || !usable(frame)) return null;
  const drawn = containedRect(box, natural);
  const u = (offset.x - drawn.x) / drawn.width;
  const v = (offset.y - drawn.y) / drawn.height;
  if (u < 0 || u >= 1 || v < 0 || v >= 1) return null;
  return { x: u * frame.width - 0.5, y: v * frame.height - 0.5 };
}

/** The CSS offset (in the element) of the point `pixel` of a `frame`-sized image:
 * the inverse of `cssToPixel`, for drawing a marker where a measurement was taken. */
export function pixelToCss(pixel: Point, box: Size, natural: Size, frame: Size = natural): Point | null {
  if (!usable(box) || !usable(natural) || !usable(frame)) return null;
  const drawn = containedRect(box, natural);
  return {
    x: drawn.x + ((pixel.x + 0.5) / frame.width) * drawn.width,
    y: drawn.y + ((pixel.y + 0.5) / frame.height) * drawn.height,
  };
}

/** Where to draw a marker `size` wide and high centred near `at` so it stays whole inside the
 * drawn image `rect` (a click at the edge would be half cut off): `at` clamped inward. */
export function keepInside(at: Point, size: Size, rect: Point & Size): Point {
  const clamp = (v: number, lo: number, span: number, half: number) =>
    span <= 2 * half ? lo + span / 2 : Math.min(lo + span - half, Math.max(lo + half, v));
  return { x: clamp(at.x, rect.x, rect.width, size.width / 2), y: clamp(at.y, rect.y, rect.height, size.height / 2) };
}

/** The left edge of a label `width` wide beside a marker centred at `x` (`gap` from its centre):
 * after it when it fits in the drawn image `rect`, else before it, and never past either edge. */
export function labelLeft(x: number, width: number, gap: number, rect: Point & Size): number {
  const right = rect.x + rect.width;
  const left = x + gap + width <= right ? x + gap : x - gap - width;
  return Math.max(rect.x, Math.min(right - width, left));
}
