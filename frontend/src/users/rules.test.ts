import { describe, expect, it } from "vitest";
import spec from "../api/openapi.json";
import type { UserPublic } from "../api/types";
import {
  changeProblem,
  countLine,
  lastLoginLine,
  disableQuestion,
  MAX_PASSWORD_CHARS,
  MIN_PASSWORD_CHARS,
  NAME_PATTERN,
  newUserProblem,
  otherAdmins,
  passwordProblem,
  ROLES,
  sortUsers,
  utcLine,
} from "./rules";

const user = (name: string, role: string, disabled = false): UserPublic => ({
  name,
  role,
  disabled,
  created_at: "2026-12-15T03:37:12Z",
  last_login_at: null,
});

describe("the server's rules", () => {
  it("are the OpenAPI document's numbers and pattern", () => {
    const schemas = spec.components.schemas;
    for (const field of [schemas.UserCreate.properties.password, schemas.PasswordReset.properties.password, schemas.PasswordChange.properties.new_password]) {
      expect(field.minLength).toBe(MIN_PASSWORD_CHARS);
      expect(field.maxLength).toBe(MAX_PASSWORD_CHARS);
    }
    expect(schemas.UserCreate.properties.name.pattern).toBe(NAME_PATTERN);
    expect(ROLES.map((r) => r.role).sort()).toEqual([...schemas.UserCreate.properties.role.enum].sort());
  });
});

describe("checks in the page", () => {
  it("refuses short, mismatched and over-long passwords", () => {
    expect(passwordProblem("short", "short")).toBe("the password needs at least 8 characters (5 typed)");
    expect(passwordProblem("long enough", "long enougH")).toBe("the password and its repeat differ: type the same twice");
    expect(passwordProblem("x".repeat(1025), "x".repeat(1025))).toContain("at most 1024");
    expect(passwordProblem("12345678", "12345678")).toBeNull();
  });

  it("checks a new user's name against the pattern and the list", () => {
    const users = [user("ann", "lab")];
    expect(newUserProblem("", "12345678", "12345678", users)).toBe("give the user a name");
    expect(newUserProblem("-bob", "12345678", "12345678", users)).toContain('the name "-bob" is not allowed');
    expect(newUserProblem("bob smith", "12345678", "12345678", users)).toContain("not allowed");
    expect(newUserProblem("x".repeat(65), "12345678", "12345678", users)).toContain("not allowed");
    expect(newUserProblem("ann", "12345678", "12345678", users)).toBe('a user "ann" exists already');
    expect(newUserProblem("ANN", "12345678", "12345678", users)).toBe('"ANN" differs from the user "ann" only by case: pick another name');
    expect(newUserProblem("bob.k_2-x", "1234567", "1234567", users)).toContain("at least 8 characters");
    expect(newUserProblem("bob.k_2-x", "12345678", "12345678", users)).toBeNull();
  });

  it("checks the own-password form: old given, new long, repeated and different", () => {
    expect(changeProblem("", "new-password", "new-password")).toBe("type your current password first");
    expect(changeProblem("old", "short", "short")).toBe("the new password needs at least 8 characters (5 typed)");
    expect(changeProblem("old", "new-password", "new-passwort")).toBe("the new password and its repeat differ: type the same twice");
    expect(changeProblem("same-password", "same-password", "same-password")).toBe("the new password is the same as the current one");
    expect(changeProblem("old", "new-password", "new-password")).toBeNull();
  });
});

describe("the list", () => {
  const users = [user("zed", "admin", true), user("bob", "operator"), user("admin", "admin"), user("amy", "support", true)];

  it("sorts enabled first, then by name, and counts", () => {
    expect(sortUsers(users).map((u) => u.name)).toEqual(["admin", "bob", "amy", "zed"]);
    expect(countLine(users)).toBe("4 users: 2 enabled (1 admin), 2 disabled");
    expect(countLine([user("admin", "admin")])).toBe("1 user: 1 enabled (1 admin)");
  });

  it("counts the other enabled admins (a disabled one does not count)", () => {
    expect(otherAdmins(users, "admin")).toBe(0);
    expect(otherAdmins(users, "bob")).toBe(1);
  });

  it("names the user in the confirm, and says when it is you", () => {
    expect(disableQuestion("bob", "admin")).toBe("Disable bob? Their log-in stops and they are logged out at once.");
    expect(disableQuestion("admin", "admin")).toContain("That is you");
    expect(utcLine("2026-12-15T03:37:12Z")).toBe("2026-12-15 03:37 UTC");
    expect(lastLoginLine("2026-12-15T04:03:59.5+00:00")).toBe("last log-in 2026-12-15 04:03 UTC");
    expect(lastLoginLine(null)).toBe("never logged in");
  });
});
