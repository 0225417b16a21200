// Names for the generated API types (schema.d.ts, from the backend's OpenAPI document), plus the
// WebSocket messages, which OpenAPI does not describe: each is built on a generated schema where
// the backend sends one (docs/live.md, docs/monitor.md).
import type { components } from "./schema";

type Schemas = components["schemas"];

export type LoginRequest = Schemas["LoginRequest"];
export type LoginPublic = Schemas["LoginPublic"];
export type UserBrief = Schemas["UserBrief"];
export type UserPublic = Schemas["UserPublic"];
export type HealthPublic = Schemas["HealthPublic"];
export type AlarmPublic = Schemas["AlarmPublic"];
export type CommandPublic = Schemas["CommandPublic"];
export type RigState = Schemas["RigStatePublic"];
export type AutoVergePublic = Schemas["AutoVergePublic"];
export type LiveSettings = Schemas["LiveSettings"];
export type LiveStatusPublic = Schemas["LiveStatusPublic"];
export type LastPairPublic = Schemas["LastPairPublic"];
export type ScalePublic = Schemas["ScalePublic"];
export type MeasurementPublic = Schemas["MeasurementPublic"];
export type ViewerPublic = Schemas["ViewerPublic"];
export type ValidationErrorItem = Schemas["ValidationError"];
export type DivePublic = Schemas["DivePublic"];
export type DiveCreate = Schemas["DiveCreate"];
export type DiveEventPublic = Schemas["EventPublic"];
export type DiveEventCreate = Schemas["EventCreate"];
export type DatasetPublic = Schemas["DatasetPublic"];
export type DatasetDetail = Schemas["DatasetDetail"];

/** The roles of the service (docs/service.md, "Policy"). */
export type Role = "operator" | "support" | "lab" | "admin";

/** An image of the live stream. */
export type LiveImageName = "left" | "right" | "disparity";

/** First text message of `WS /api/ws/live`: the options in force and the pipeline's status. */
export interface LiveHello {
  type: "hello";
  options: Record<string, unknown>;
  status: LiveStatusPublic;
}

/** The header of one live frame: `LiveResult.stats()` plus the stream's own fields. */
export interface LiveFrameHeader extends LastPairPublic {
  type: "frame";
  /** Capture stamp of the pair (t_left), UTC seconds. */
  time: number;
  /** The images that follow, one binary message each, in this order. */
  images: LiveImageName[];
  /** The server's clock when the header went out, UTC seconds. */
  sent_at: number;
  client: { sent: number; missed: number; skipped: number };
}

/** Text messages of `WS /api/ws/telemetry` that the shell reads (others are passed through). */
export type TelemetryMessage =
  | { type: "hello"; user: string; alarms: AlarmPublic[]; dive_id: number | null; latest: unknown }
  | { type: "alarm"; change: "raised" | "acknowledged" | "cleared"; alarm: AlarmPublic }
  | { type: "sample"; sample: Record<string, unknown> }
  | { type: "gap" | "shutdown" | "dive" | "dive_event"; [key: string]: unknown };
