import { describe, expect, it } from "vitest";
import { shownSize } from "./dom";

describe("shownSize", () => {
  it("keeps the last frame's size while a new frame's src loads (Chromium reports 0 x 0)", () => {
    const img = { naturalWidth: 0, naturalHeight: 0 } as HTMLImageElement;
    expect(shownSize(img)).toEqual({ width: 0, height: 0 }); // before the first frame: unknown
    Object.assign(img, { naturalWidth: 323, naturalHeight: 241 });
    expect(shownSize(img)).toEqual({ width: 323, height: 241 });
    Object.assign(img, { naturalWidth: 0, naturalHeight: 0 }); // the next src set, not loaded yet
    expect(shownSize(img)).toEqual({ width: 323, height: 241 });
    Object.assign(img, { naturalWidth: 646, naturalHeight: 482 }); // a new size is taken at once
    expect(shownSize(img)).toEqual({ width: 646, height: 482 });
  });
});
