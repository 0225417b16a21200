// Copies Swagger UI (the npm package swagger-ui-dist, pinned in package.json) into
// dist/assets/swagger/ after `vite build`, so the backend's /docs page works on a rig computer
// without the internet (backend/api/docs_page.py points FastAPI's Swagger UI page at these files).
import { copyFileSync, mkdirSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";

const FILES = ["swagger-ui-bundle.js", "swagger-ui.css", "favicon-32x32.png", "LICENSE", "NOTICE"];
const here = dirname(fileURLToPath(import.meta.url));
const from = join(here, "..", "node_modules", "swagger-ui-dist");
const to = join(here, "..", "dist", "assets", "swagger");
mkdirSync(to, { recursive: true });
for (const name of FILES) copyFileSync(join(from, name), join(to, name));
