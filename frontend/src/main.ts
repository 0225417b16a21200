// Entry point (index.html loads it; Vite bundles it into dist/assets).
import "./style.css";
import { App } from "./app";

const root = document.getElementById("app");
if (root) new App(root).start();
