import { describe, expect, it } from "vitest";
import { detailLine, errorLine } from "./errors";

describe("errorLine", () => {
  it("uses the detail string of a 4xx", () => {
    expect(errorLine(401, "Unauthorized", { detail: "wrong user name or password" })).toBe(
      "wrong user name or password",
    );
    expect(errorLine(403, "Forbidden", { detail: "role 'support' may not do this (needs one of: admin, operator)" }))
      .toBe("role 'support' may not do this (needs one of: admin, operator)");
  });

  it("joins a 422 list into one line naming each field without the request part", () => {
    const body = {
      detail: [
        { loc: ["body", "matcher", "block_size"], msg: "block_size must be odd and within 1..255 for sgbm, got 4", type: "value_error" },
        { loc: ["query", "x"], msg: "Input should be a valid number" },
      ],
    };
    expect(errorLine(422, "Unprocessable Content", body)).toBe(
      "matcher.block_size: block_size must be odd and within 1..255 for sgbm, got 4; x: Input should be a valid number",
    );
  });

  it("falls back to the status line, short text bodies and no answer at all", () => {
    expect(errorLine(500, "Internal Server Error", null)).toBe("500 Internal Server Error");
    expect(errorLine(502, "Bad Gateway", "<html>proxy</html>")).toBe("502 Bad Gateway");
    expect(errorLine(409, "", "already running")).toBe("409 already running");
    expect(errorLine(0, "", null)).toMatch(/does not answer/);
  });

  it("keeps odd details readable", () => {
    expect(detailLine("  ")).toBeNull();
    expect(detailLine([])).toBeNull();
    expect(detailLine({ reason: "x" })).toBe('{"reason":"x"}');
    expect(detailLine([{ msg: "no location" }, "plain"])).toBe("no location; plain");
    expect(detailLine([{ loc: ["body"], msg: "Field required" }])).toBe("body: Field required");
  });
});
