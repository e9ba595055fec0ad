/* The API docs page: Swagger UI over the box's own /api/openapi.json (no inline script: the
 * box's Content-Security-Policy allows scripts from itself only). */
"use strict";
window.addEventListener("DOMContentLoaded", () => {
  window.moltDocs = window.SwaggerUIBundle({
    url: "/api/openapi.json",
    dom_id: "#swagger-ui",
    deepLinking: true,
    validatorUrl: null,          // no call to an outside validator
    tryItOutEnabled: false,
    persistAuthorization: false,
    onComplete: () => { window.moltDocsReady = true; },
  });
});
