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
  return `${(m?.algorithm ?? "sgbm").toUpperCase()} block ${m?.block_size ?? 5}, range ${range}; ` +
    `enhancement: ${on.length ? on.join(", ") : "off"}`;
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
    form = h(
      "form",
      { class: "settings-form", "data-testid": "live-settings-form", hidden: true },
      h("label", {}, "Matcher", algorithm),
      h("label", {}, "Block size (odd)", block),
      h("label", {}, "Working range, m", h("span", { class: "pair" }, rangeMin, "–", rangeMax)),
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
          block_size: Number(block.value),
          range_m: [Number(rangeMin.value), Number(rangeMax.value)],
        },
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
