import { describe, expect, it } from "vitest";
import { containedRect, cssToPixel, keepInside, labelLeft, pixelToCss } from "./pointer";

const natural = { width: 323, height: 241 }; // the quarter-size simulated frames

describe("containedRect", () => {
  it("letterboxes a wider image top and bottom, a taller one left and right", () => {
    const wide = containedRect({ width: 400, height: 300 }, natural);
    expect(wide.x).toBe(0);
    expect(wide.width).toBe(400);
    expect(wide.height).toBeCloseTo(400 * (241 / 323), 9);
    expect(wide.y).toBeCloseTo((300 - wide.height) / 2, 9);
    const tall = containedRect({ width: 400, height: 100 }, natural);
    expect(tall.y).toBe(0);
    expect(tall.x).toBeCloseTo((400 - (100 * 323) / 241) / 2, 9);
  });
});

describe("cssToPixel", () => {
  it("maps the drawn corners to the pixel edges and the centre to the centre", () => {
    const box = { width: 400, height: 300 };
    const drawn = containedRect(box, natural);
    const topLeft = cssToPixel({ x: drawn.x, y: drawn.y }, box, natural)!;
    expect(topLeft.x).toBeCloseTo(-0.5, 9);
    expect(topLeft.y).toBeCloseTo(-0.5, 9);
    const centre = cssToPixel({ x: 200, y: 150 }, box, natural)!;
    expect(centre.x).toBeCloseTo(161, 9); // (323 - 1) / 2
    expect(centre.y).toBeCloseTo(120, 9);
  });

  it("refuses the letterbox bars and an image that has not loaded", () => {
    const box = { width: 400, height: 300 };
    const drawn = containedRect(box, natural);
    expect(cssToPixel({ x: 200, y: drawn.y - 1 }, box, natural)).toBeNull();
    expect(cssToPixel({ x: 200, y: drawn.y + drawn.height }, box, natural)).toBeNull();
    expect(cssToPixel({ x: -1, y: 150 }, box, natural)).toBeNull();
    expect(cssToPixel({ x: 10, y: 150 }, box, { width: 0, height: 0 })).toBeNull();
  });

  it("scales to the measured frame when the shown image is smaller (a scaled stream)", () => {
    const box = { width: 646, height: 482 };
    const shown = { width: 323, height: 241 };
    const frame = { width: 646, height: 482 };
    const p = cssToPixel({ x: 100.5, y: 50.5 }, box, shown, frame)!;
    expect(p.x).toBeCloseTo(100, 9);
    expect(p.y).toBeCloseTo(50, 9);
  });

  it("is undone by pixelToCss (the marker sits where the click was)", () => {
    const box = { width: 387.5, height: 290.6 };
    for (const offset of [{ x: 3, y: 20 }, { x: 200, y: 150 }, { x: 380, y: 270 }]) {
      const pixel = cssToPixel(offset, box, natural)!;
      const back = pixelToCss(pixel, box, natural)!;
      expect(back.x).toBeCloseTo(offset.x, 9);
      expect(back.y).toBeCloseTo(offset.y, 9);
    }
  });
});

describe("markers and labels at the image's edge", () => {
  const rect = { x: 0, y: 10, width: 400, height: 300 };
  const marker = { width: 24, height: 24 };
  it("keeps a marker whole inside the drawn image", () => {
    expect(keepInside({ x: 200, y: 100 }, marker, rect)).toEqual({ x: 200, y: 100 });
    expect(keepInside({ x: 0.5, y: 10.5 }, marker, rect)).toEqual({ x: 12, y: 22 });
    expect(keepInside({ x: 399, y: 309 }, marker, rect)).toEqual({ x: 388, y: 298 });
    expect(keepInside({ x: 5, y: 5 }, marker, { x: 0, y: 0, width: 10, height: 10 })).toEqual({ x: 5, y: 5 });
  });
  it("puts a label after its marker, before it near the right edge, never outside", () => {
    expect(labelLeft(100, 60, 18, rect)).toBe(118);
    expect(labelLeft(370, 60, 18, rect)).toBe(292);
    expect(labelLeft(30, 500, 18, rect)).toBe(0);
  });
});
