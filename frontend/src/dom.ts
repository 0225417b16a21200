// A few DOM helpers: the dashboard is plain TypeScript modules, no framework.

type Child = Node | string | number | null | undefined | false;
type Attrs = Record<string, string | number | boolean | null | undefined | EventListener>;

/** `h("button", {class: "big", onclick: go}, "Stop")`: an element with attributes and children. */
export function h<K extends keyof HTMLElementTagNameMap>(
  tag: K,
  attrs: Attrs = {},
  ...children: Child[]
): HTMLElementTagNameMap[K] {
  const element = document.createElement(tag);
  for (const [name, value] of Object.entries(attrs)) {
    if (value === null || value === undefined || value === false) continue;
    if (typeof value === "function") element.addEventListener(name.replace(/^on/, ""), value);
    else if (value === true) element.setAttribute(name, "");
    else element.setAttribute(name, String(value));
  }
  append(element, ...children);
  return element;
}

export function append(parent: Node, ...children: Child[]): void {
  for (const child of children) {
    if (child === null || child === undefined || child === false) continue;
    parent.appendChild(child instanceof Node ? child : document.createTextNode(String(child)));
  }
}

/** Replace the children of `parent`. */
export function replace(parent: Node, ...children: Child[]): void {
  while (parent.firstChild) parent.removeChild(parent.firstChild);
  append(parent, ...children);
}

/** A number with `digits` decimals, or an en dash when missing. */
export function fmt(value: number | null | undefined, digits = 1, unit = ""): string {
  if (value === null || value === undefined || !Number.isFinite(value)) return "–";
  return value.toFixed(digits) + (unit ? ` ${unit}` : "");
}

const lastShown = new WeakMap<HTMLImageElement, { width: number; height: number }>();

/** The pixel size of the image `img` shows: its natural size, or while a new frame's `src` is
 * loading (Chromium reports 0 x 0 for those few milliseconds) the size of the frame before, so a
 * click or a marker in that moment is not lost. Zero only before the first frame. */
export function shownSize(img: HTMLImageElement): { width: number; height: number } {
  const natural = { width: img.naturalWidth, height: img.naturalHeight };
  if (natural.width > 0 && natural.height > 0) {
    lastShown.set(img, natural);
    return natural;
  }
  return lastShown.get(img) ?? natural;
}
