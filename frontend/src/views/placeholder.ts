// A view that is not built yet: says so plainly and what it will hold (docs/frontend.md, "To do").
import { h } from "../dom";
import type { View } from "./view";

export function placeholder(id: string, title: string, plan: string): View {
  return {
    id,
    title,
    mount(root) {
      root.append(
        h(
          "section",
          { class: "panel placeholder", "data-testid": `view-${id}` },
          h("h2", {}, title),
          h("p", { class: "big" }, "Not built yet."),
          h("p", {}, plan),
        ),
      );
      return () => undefined;
    },
  };
}
