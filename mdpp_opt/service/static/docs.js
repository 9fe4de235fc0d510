// The API reference at /docs, drawn from /openapi.json by hand-written code: the service
// needs nothing from elsewhere (FastAPI's Swagger UI would load from a CDN).
"use strict";

function node(tag, text, cls) {
  const el = document.createElement(tag);
  if (text !== undefined) el.textContent = text;
  if (cls) el.className = cls;
  return el;
}

function typeOf(schema) {
  if (!schema) return "";
  if (schema.$ref) return schema.$ref.split("/").pop();
  if (schema.anyOf) return schema.anyOf.map(typeOf).join(" | ");
  if (schema.enum) return schema.enum.map((v) => JSON.stringify(v)).join(" | ");
  if (schema.const !== undefined) return JSON.stringify(schema.const);
  if (schema.type === "array") return typeOf(schema.items) + "[]";
  if (schema.type === "object" && schema.additionalProperties) return "{string: " + typeOf(schema.additionalProperties) + "}";
  return schema.type || "any";
}

function limits(schema) {
  const out = [];
  for (const [k, sign] of [["exclusiveMinimum", ">"], ["minimum", ">="], ["exclusiveMaximum", "<"], ["maximum", "<="]]) {
    if (schema[k] !== undefined) out.push(sign + " " + schema[k]);
  }
  if (schema.default !== undefined) out.push("default " + JSON.stringify(schema.default));
  return out.join(", ");
}

function table(rows, head) {
  const t = node("table");
  const h = node("tr");
  head.forEach((c) => h.appendChild(node("th", c)));
  t.appendChild(h);
  for (const row of rows) {
    const tr = node("tr");
    row.forEach((c) => tr.appendChild(node("td", c)));
    t.appendChild(tr);
  }
  return t;
}

async function main() {
  const api = await (await fetch("/openapi.json")).json();
  document.title = api.info.title + " " + api.info.version;
  document.getElementById("intro").textContent = api.info.title + " " + api.info.version + ". " + (api.info.description || "");
  const paths = document.getElementById("paths");
  for (const [path, item] of Object.entries(api.paths)) {
    for (const [method, op] of Object.entries(item)) {
      const box = node("div", undefined, "op");
      const title = node("div");
      title.appendChild(node("span", method.toUpperCase(), "method " + method.toUpperCase()));
      title.appendChild(node("code", path));
      box.appendChild(title);
      if (op.description || op.summary) box.appendChild(node("p", (op.description || op.summary).replace(/``/g, "")));
      const params = (op.parameters || []).map((p) => [p.name + " (" + p.in + ")", typeOf(p.schema), limits(p.schema || {})]);
      if (params.length) box.appendChild(table(params, ["parameter", "type", ""]));
      if (op.requestBody) {
        const body = Object.entries(op.requestBody.content).map(([media, c]) => [media, typeOf(c.schema)]);
        box.appendChild(table(body, ["request body", "schema"]));
      }
      const answers = Object.entries(op.responses || {}).map(([code, r]) => {
        const content = r.content ? Object.entries(r.content).map(([m, c]) => m + (c.schema ? " " + typeOf(c.schema) : "")).join(", ") : "";
        return [code, r.description || "", content];
      });
      box.appendChild(table(answers, ["status", "", "content"]));
      paths.appendChild(box);
    }
  }
  const schemas = document.getElementById("schemas");
  for (const [name, schema] of Object.entries(api.components.schemas)) {
    const box = node("div", undefined, "op");
    box.id = name;
    box.appendChild(node("strong", name));
    if (schema.description) box.appendChild(node("p", schema.description));
    const required = new Set(schema.required || []);
    const rows = Object.entries(schema.properties || {}).map(([k, p]) => [
      k + (required.has(k) ? " *" : ""), typeOf(p), [p.description || "", limits(p)].filter(Boolean).join("; "),
    ]);
    if (rows.length) box.appendChild(table(rows, ["field (* required)", "type", ""]));
    schemas.appendChild(box);
  }
}

window.addEventListener("DOMContentLoaded", () => {
  main().catch((e) => { document.getElementById("intro").textContent = "cannot read /openapi.json: " + e.message; });
});
