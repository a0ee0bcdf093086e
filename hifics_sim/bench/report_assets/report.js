// hifics-bench report: tabs and the episode browser. The address's #fragment holds the state
// (e.g. #tab=episodes&grounder=oracle&outcome=missed), so a view can be bookmarked, shared and opened as such:
// "tab" names the section shown; every other key is a <select data-facet="KEY"> keeping the cards with that value.
// The cards are not in the page: the index (#card-index) holds each card's combination of filter values, and the
// cards' HTML is in scripts beside the page (cards/chunk-NNNN.js, each calling hificsCards), added as <script src>
// when one of their cards is about to be shown: a page opened from the file system may not fetch a file, but it
// may load a script. The first "page" cards that match show, and as many more per click on "Show more".
"use strict";
(function () {
  var sections = Array.prototype.slice.call(document.querySelectorAll("section[data-tab]"));
  var links = Array.prototype.slice.call(document.querySelectorAll("nav.tabs a[data-tab]"));
  var selects = Array.prototype.slice.call(document.querySelectorAll("select[data-facet]"));
  var shown = document.getElementById("shown");
  var box = document.getElementById("cards");
  var more = document.getElementById("more");
  var index = JSON.parse(document.getElementById("card-index").textContent);
  var tab = sections.length ? sections[0].dataset.tab : "";
  var limit = index.page;
  var chunks = {}; // chunk number -> its cards' HTML, once its script ran
  var loading = {}; // chunk number -> true while its script loads
  var broken = null; // the address of a chunk that did not load

  window.hificsCards = function (number, cards) {
    chunks[number] = cards;
    delete loading[number];
    render();
  };

  function chosen() {
    var wanted = {};
    selects.forEach(function (select) {
      if (select.value !== "") wanted[select.dataset.facet] = select.value;
    });
    return wanted;
  }

  // The numbers of the cards that match the filters, in the page's order: each combination is tested once.
  function matching() {
    var wanted = chosen();
    var keep = index.combos.map(function (combo) {
      return index.facets.every(function (facet, f) {
        return !(facet in wanted) || index.values[f][combo[f]] === wanted[facet];
      });
    });
    var ids = [];
    index.cards.forEach(function (combo, id) {
      if (keep[combo]) ids.push(id);
    });
    return ids;
  }

  function chunkAddress(number) {
    var name = String(number);
    while (name.length < 4) name = "0" + name;
    return index.folder + "/chunk-" + name + ".js";
  }

  function load(number) {
    if (loading[number]) return;
    loading[number] = true;
    var script = document.createElement("script");
    script.src = chunkAddress(number);
    script.onerror = function () {
      delete loading[number];
      broken = chunkAddress(number);
      render();
    };
    document.head.appendChild(script);
  }

  function showCards(ids) {
    var page = ids.slice(0, limit);
    if (broken !== null) {
      box.textContent = broken + " could not be loaded: rebuild the report (hifics-bench report DIR)";
      return;
    }
    var missing = [];
    page.forEach(function (id) {
      var number = Math.floor(id / index.chunk);
      if (!(number in chunks) && missing.indexOf(number) < 0) missing.push(number);
    });
    if (missing.length) { // shown when the last of them has arrived (hificsCards renders again)
      box.setAttribute("aria-busy", "true");
      missing.forEach(load);
      return;
    }
    box.removeAttribute("aria-busy");
    box.innerHTML = page.map(function (id) {
      return chunks[Math.floor(id / index.chunk)][id % index.chunk] || "";
    }).join("");
    document.body.dataset.rendered = String(page.length);
    var rest = ids.length - page.length;
    more.hidden = rest <= 0;
    more.textContent = "Show " + Math.min(rest, index.page) + " more (" + rest + " not shown)";
  }

  function render() {
    sections.forEach(function (section) { section.hidden = section.dataset.tab !== tab; });
    links.forEach(function (link) { link.classList.toggle("active", link.dataset.tab === tab); });
    var ids = matching();
    shown.textContent = ids.length + " of " + index.cards.length + " episodes";
    document.body.dataset.shown = String(ids.length);
    if (tab === "episodes") showCards(ids); // the cards' scripts load only once the cards are looked at
  }

  // A part of the address that does not decode (a hand-edited or cut "%E0%A4%A") is left out: the rest still
  // applies, and the page's script goes on.
  function decoded(text) {
    try {
      return decodeURIComponent(text);
    } catch (error) {
      return null;
    }
  }

  function fromFragment() {
    var values = Object.create(null); // no inherited keys: "#__proto__=x" is a key like any other
    window.location.hash.replace(/^#/, "").split("&").forEach(function (pair) {
      var at = pair.indexOf("=");
      var key = at > 0 ? decoded(pair.slice(0, at)) : null;
      var value = at > 0 ? decoded(pair.slice(at + 1)) : null;
      if (key !== null && value !== null) values[key] = value;
    });
    var known = sections.some(function (section) { return section.dataset.tab === values.tab; });
    if (known) tab = values.tab;
    selects.forEach(function (select) {
      var value = values[select.dataset.facet];
      var listed = Array.prototype.some.call(select.options, function (option) { return option.value === value; });
      select.value = value !== undefined && listed ? value : "";
    });
    limit = index.page;
  }

  function toFragment() {
    var wanted = chosen();
    var parts = ["tab=" + encodeURIComponent(tab)].concat(Object.keys(wanted).map(function (facet) {
      return encodeURIComponent(facet) + "=" + encodeURIComponent(wanted[facet]);
    }));
    history.replaceState(null, "", "#" + parts.join("&"));
  }

  links.forEach(function (link) {
    link.addEventListener("click", function (event) {
      event.preventDefault();
      tab = link.dataset.tab;
      toFragment();
      render();
      window.scrollTo(0, 0);
    });
  });
  selects.forEach(function (select) {
    select.addEventListener("change", function () {
      limit = index.page;
      toFragment();
      render();
    });
  });
  more.addEventListener("click", function () {
    limit += index.page;
    render();
  });
  window.addEventListener("hashchange", function () { fromFragment(); render(); });
  fromFragment();
  render();
})();
