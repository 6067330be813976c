"""The report page's one inline script and its styles: sortable, filterable tables and the opening plant map.

Vanilla JavaScript, no library and nothing fetched, so the page works offline.
It only enhances markup that is readable without it: a table marked
``data-pw-table`` gets a filter box and clickable column headers; a plant map
(``div.pw-map``, :func:`plantwise.report.plant_map.plant_map`) opens the box
clicked (its level is kept in a ``<template>``) and shows the path back up.
"""

from __future__ import annotations

__all__ = ["SCRIPT", "CSS"]

CSS = """
.pw-filter { margin: 0.6rem 0 0; display: flex; gap: 0.8rem; align-items: center; font-size: 0.9rem; }
.pw-filter input { padding: 0.25rem 0.4rem; min-width: 16rem; }
.pw-filter output { color: #566577; }
table[data-pw-table] th { cursor: pointer; user-select: none; }
table[data-pw-table] th[aria-sort="ascending"]::after { content: " \\25B2"; font-size: 0.7em; }
table[data-pw-table] th[aria-sort="descending"]::after { content: " \\25BC"; font-size: 0.7em; }
.pw-scroll { max-height: 36rem; overflow: auto; margin: 1rem 0; }
.pw-scroll table { margin: 0; }
.pw-scroll thead th { position: sticky; top: 0; }
.pw-map { background: white; border: 1px solid #e1e6ec; padding: 0.6rem; margin: 1rem 0; }
.pw-crumbs { font-size: 0.9rem; margin-bottom: 0.4rem; }
.pw-crumbs button { background: none; border: none; color: #2b4c7e; text-decoration: underline; cursor: pointer;
                    font: inherit; padding: 0; }
.pw-view { overflow: auto; max-height: 44rem; }
.pw-view svg { display: block; font-family: inherit; }
.pw-map [data-open] { cursor: pointer; }
.pw-map [data-open]:hover rect, .pw-map [data-open]:focus rect { stroke: #b0622d; }
"""

SCRIPT = """
(function () {
  "use strict";

  function value(cell, numeric) {
    var text = cell ? cell.textContent.trim() : "";
    if (!numeric) { return text; }
    var x = parseFloat(text);
    return isNaN(x) ? "" : x;
  }

  function compare(a, b) {
    if (a === "" || b === "") { return (a === "") - (b === ""); }
    if (typeof a === "number") { return a - b; }
    return a.localeCompare(b, undefined, {numeric: true, sensitivity: "base"});
  }

  function sortable(table) {
    var body = table.tBodies[0];
    var heads = table.tHead.rows[0].cells;
    Array.prototype.forEach.call(heads, function (th, col) {
      th.tabIndex = 0;
      th.setAttribute("aria-sort", "none");
      function sort() {
        var down = th.getAttribute("aria-sort") === "ascending";
        var rows = Array.prototype.slice.call(body.rows);
        var numeric = rows.some(function (r) { return r.cells[col] && r.cells[col].classList.contains("num"); });
        var keyed = rows.map(function (r, i) { return [value(r.cells[col], numeric), i, r]; });
        keyed.sort(function (x, y) {
          var c = compare(x[0], y[0]);
          if (c !== 0 && x[0] !== "" && y[0] !== "" && down) { c = -c; }
          return c || x[1] - y[1];
        });
        keyed.forEach(function (k) { body.appendChild(k[2]); });
        Array.prototype.forEach.call(heads, function (h) { h.setAttribute("aria-sort", "none"); });
        th.setAttribute("aria-sort", down ? "descending" : "ascending");
      }
      th.addEventListener("click", sort);
      th.addEventListener("keydown", function (e) {
        if (e.key === "Enter" || e.key === " ") { e.preventDefault(); sort(); }
      });
    });
  }

  function filterable(table) {
    var body = table.tBodies[0];
    var box = document.createElement("div");
    box.className = "pw-filter";
    var input = document.createElement("input");
    input.type = "search";
    input.placeholder = "filter rows (all words must match)";
    input.setAttribute("aria-label", "Filter the rows of the table below");
    var count = document.createElement("output");
    box.appendChild(input);
    box.appendChild(count);
    var anchor = table.parentNode.classList.contains("pw-scroll") ? table.parentNode : table;
    anchor.parentNode.insertBefore(box, anchor);
    function apply() {
      var words = input.value.toLowerCase().split(/\\s+/).filter(Boolean);
      var shown = 0;
      Array.prototype.forEach.call(body.rows, function (row) {
        var text = row.textContent.toLowerCase();
        row.hidden = !words.every(function (w) { return text.indexOf(w) >= 0; });
        shown += row.hidden ? 0 : 1;
      });
      count.textContent = shown + " of " + body.rows.length + " rows";
    }
    input.addEventListener("input", apply);
    apply();
  }

  function plantMap(map) {
    var view = map.querySelector(".pw-view");
    var crumbs = map.querySelector(".pw-crumbs");
    var root = map.getAttribute("data-root");
    var levels = {};
    levels[root] = {title: map.getAttribute("data-title"), parent: null, content: document.createDocumentFragment()};
    Array.prototype.slice.call(view.childNodes).forEach(function (n) {
      levels[root].content.appendChild(n.cloneNode(true));
    });
    map.querySelectorAll("template[data-level]").forEach(function (t) {
      levels[t.getAttribute("data-level")] = {title: t.getAttribute("data-title"),
                                              parent: t.getAttribute("data-parent"), content: t.content};
    });
    function open(id) {
      var level = levels[id];
      if (!level) { return; }
      view.replaceChildren(level.content.cloneNode(true));
      var path = [];
      for (var k = id; k !== null; k = levels[k].parent) { path.unshift(k); }
      crumbs.replaceChildren();
      path.forEach(function (k, i) {
        if (i > 0) { crumbs.appendChild(document.createTextNode(" \\u203A ")); }
        if (k === id) {
          var here = document.createElement("strong");
          here.textContent = levels[k].title;
          crumbs.appendChild(here);
        } else {
          var up = document.createElement("button");
          up.type = "button";
          up.textContent = levels[k].title;
          up.addEventListener("click", function () { open(k); });
          crumbs.appendChild(up);
        }
      });
      map.setAttribute("data-level", id);
    }
    function target(e) { return e.target.closest ? e.target.closest("[data-open]") : null; }
    view.addEventListener("click", function (e) {
      var t = target(e);
      if (t) { open(t.getAttribute("data-open")); }
    });
    view.addEventListener("keydown", function (e) {
      var t = target(e);
      if (t && (e.key === "Enter" || e.key === " ")) { e.preventDefault(); open(t.getAttribute("data-open")); }
    });
    open(root);
  }

  document.querySelectorAll("table[data-pw-table]").forEach(function (t) { sortable(t); filterable(t); });
  document.querySelectorAll(".pw-map").forEach(plantMap);
})();
"""
