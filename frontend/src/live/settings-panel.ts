// The live pipeline's settings: a read-only summary for every user; the form to change them
// (PUT /api/live/settings) only for the roles that may (operator, admin).
import { ApiError } from "../api/errors";
import type { LiveSettings } from "../api/types";
import { h, replace } from "../dom";
import type { ViewContext } from "../views/view";

const ATTENUATION = [
  [0, "off"],
  [0.05, "deep ocean (0.05 /m)"],
  [0.2, "coastal (0.2 /m)"],
  [0.33, "bay (0.33 /m)"],
] as const;

/** One line describing the settings in force. */
export function settingsSummary(s: LiveSettings): string {
  const m = s.matcher;
  const e = s.enhance;
  const range = m?.range_m ? `${m.range_m[0]}–${m.range_m[1]} m` : "";
  const on = [
    e?.contrast_mask ? "contrast mask" : "",
    e?.clahe ? "CLAHE" : "",
    e?.attenuation_per_m ? `attenuation ${e.attenuation_per_m} /m` : "",
  ].filter(Boolean);
  const c = s.cloud;
  const cloud = c?.enabled === false ? "off" : `voxel ${((c?.voxel_m ?? 0.01) * 100).toFixed(1)} cm`;
  return `${(m?.algorithm ?? "sgbm").toUpperCase()} block ${m?.block_size ?? 5}, range ${range}; ` +
    `enhancement: ${on.length ? on.join(", ") : "off"}; cloud: ${cloud}`;
}

/** A number field's value for the server: an empty field is NaN (sent as null: the server's
 * 422 says the field wants a number), never a silent 0. */
export function fieldNumber(value: string): number {
  return value.trim() === "" ? Number.NaN : Number(value);
}

export function settingsPanel(context: ViewContext): { element: HTMLElement; load: () => void } {
  const summary = h("p", { class: "settings-summary", "data-testid": "live-settings-summary" }, "…");
  const message = h("p", { class: "form-message", role: "status" });
  const element = h("section", { class: "panel" }, h("h2", {}, "Pipeline settings"), summary);
  const canChange = context.may("live.settings");

  const algorithm = h(
    "select",
    { name: "algorithm", "data-control": "live-settings" },
    h("option", { value: "sgbm" }, "SGBM (better)"),
    h("option", { value: "bm" }, "BM (faster, grey)"),
  );
  const block = h("input", {
    name: "block_size", type: "number", min: 1, max: 255, step: 2, "data-control": "live-settings",
  });
  const rangeMin = h("input", { name: "range_min", type: "number", min: 0.01, step: "any", "data-control": "live-settings" });
  const rangeMax = h("input", { name: "range_max", type: "number", min: 0.01, step: "any", "data-control": "live-settings" });
  const uniqueness = h("input", { name: "uniqueness_ratio", type: "number", step: 1, "data-control": "live-settings" });
  const speckleWindow = h("input", { name: "speckle_window_px", type: "number", step: 1, "data-control": "live-settings" });
  const speckleRange = h("input", { name: "speckle_range_px", type: "number", step: 1, "data-control": "live-settings" });
  const cloudOn = h("input", { name: "cloud_enabled", type: "checkbox", "data-control": "live-settings" });
  const voxel = h("input", { name: "voxel_m", type: "number", step: "any", "data-control": "live-settings" });
  const contrast = h("input", { name: "contrast_mask", type: "checkbox", "data-control": "live-settings" });
  const clahe = h("input", { name: "clahe", type: "checkbox", "data-control": "live-settings" });
  const attenuation = h("select", { name: "attenuation", "data-control": "live-settings" });
  for (const [value, label] of ATTENUATION) attenuation.append(h("option", { value }, label));

  let form: HTMLFormElement | null = null; // shown once the settings in force are known
  const fill = (s: LiveSettings) => {
    replace(summary, settingsSummary(s));
    if (form) form.hidden = false;
    algorithm.value = s.matcher?.algorithm ?? "sgbm";
    block.value = String(s.matcher?.block_size ?? 5);
    rangeMin.value = String(s.matcher?.range_m?.[0] ?? "");
    rangeMax.value = String(s.matcher?.range_m?.[1] ?? "");
    uniqueness.value = String(s.matcher?.uniqueness_ratio ?? 10);
    speckleWindow.value = String(s.matcher?.speckle_window_px ?? 100);
    speckleRange.value = String(s.matcher?.speckle_range_px ?? 2);
    cloudOn.checked = s.cloud?.enabled ?? true;
    voxel.value = String(s.cloud?.voxel_m ?? 0.01);
    contrast.checked = Boolean(s.enhance?.contrast_mask);
    clahe.checked = Boolean(s.enhance?.clahe);
    attenuation.value = String(s.enhance?.attenuation_per_m ?? 0);
  };

  const load = () => {
    context.api
      .get("/api/live/settings")
      .then(fill)
      .catch((e: unknown) => replace(summary, e instanceof ApiError ? e.message : String(e)));
  };

  if (canChange) {
    const apply = h("button", { type: "submit", class: "primary", "data-control": "live-settings" }, "Apply");
    // novalidate: the server checks every value and its 422 names the field in its own words
    form = h(
      "form",
      { class: "settings-form", "data-testid": "live-settings-form", hidden: true, novalidate: true },
      h("label", {}, "Matcher", algorithm),
      h("label", {}, "Block size (odd)", block),
      h("label", {}, "Working range, m", h("span", { class: "pair" }, rangeMin, "–", rangeMax)),
      h("label", {}, "Uniqueness, % (0–100)", uniqueness),
      h("label", {}, "Speckle filter: window, px (0 off) · range, px", h("span", { class: "pair" }, speckleWindow, "·", speckleRange)),
      h("label", { class: "check" }, cloudOn, "Point cloud (3D view)"),
      h("label", {}, "Cloud voxel, m (0: every point)", voxel),
      h("label", { class: "check" }, contrast, "Contrast mask"),
      h("label", { class: "check" }, clahe, "CLAHE"),
      h("label", {}, "Attenuation restoration", attenuation),
      apply,
      message,
    );
    form.addEventListener("submit", (event) => {
      event.preventDefault();
      apply.disabled = true;
      replace(message, "applying…");
      message.className = "form-message";
      const change = {
        matcher: {
          algorithm: algorithm.value,
          block_size: fieldNumber(block.value),
          range_m: [fieldNumber(rangeMin.value), fieldNumber(rangeMax.value)],
          uniqueness_ratio: fieldNumber(uniqueness.value),
          speckle_window_px: fieldNumber(speckleWindow.value),
          speckle_range_px: fieldNumber(speckleRange.value),
        },
        cloud: { enabled: cloudOn.checked, voxel_m: fieldNumber(voxel.value) },
        enhance: {
          contrast_mask: contrast.checked,
          clahe: clahe.checked,
          attenuation_per_m: Number(attenuation.value),
        },
      };
      context.api
        .put("/api/live/settings", change)
        .then((s) => {
          fill(s);
          replace(message, "applied: the next frame uses them");
        })
        .catch((e: unknown) => {
          message.className = "form-message error";
          replace(message, e instanceof ApiError ? e.message : String(e));
        })
        .finally(() => {
          apply.disabled = false;
        });
    });
    element.append(form);
  }
  return { element, load };
}
