// Vite builds the dashboard into dist/ (served by the backend at /, its files under /assets).
// `npm run dev` serves the sources with hot reload and passes /api (HTTP and WebSocket) to a
// backend on 127.0.0.1:8000 (`make run`).
import { defineConfig } from "vitest/config";

export default defineConfig({
  build: {
    outDir: "dist",
    assetsDir: "assets",
    emptyOutDir: true,
    target: "es2022",
    chunkSizeWarningLimit: 400,
  },
  server: {
    proxy: { "/api": { target: "http://127.0.0.1:8000", ws: true } },
  },
  test: {
    include: ["src/**/*.test.ts"],
    environment: "node",
  },
});
