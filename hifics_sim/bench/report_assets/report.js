// hifics-bench report: tabs and the episode browser's filters. The address's #fragment holds the state
// (e.g. #tab=episodes&grounder=oracle&outcome=missed), so a view can be bookmarked, shared and opened as such:
// "tab" names the section shown; every other key is a <select data-facet="KEY"> keeping the cards whose
// data-KEY matches. Without scripts every section shows, one below the other.
"use strict";
(function () {
  var sections = Array.prototype.slice.call(document.querySelectorAll("section[data-tab]"));
  var links = Array.prototype.slice.call(document.querySelectorAll("nav.tabs a[data-tab]"));
  var selects = Array.prototype.slice.call(document.querySelectorAll("select[data-facet]"));
  var cards = Array.prototype.slice.call(document.querySelectorAll(".card[data-episode]"));
  var shown = document.getElementById("shown");
  var tab = sections.length ? sections[0].dataset.tab : "";

  function chosen() {
    var wanted = {};
    selects.forEach(function (select) {
      if (select.value !== "") wanted[select.dataset.facet] = select.value;
    });
    return wanted;
  }

  function render() {
    sections.forEach(function (section) { section.hidden = section.dataset.tab !== tab; });
    links.forEach(function (link) { link.classList.toggle("active", link.dataset.tab === tab); });
    var wanted = chosen();
    var count = 0;
    cards.forEach(function (card) {
      var keep = Object.keys(wanted).every(function (facet) { return card.dataset[facet] === wanted[facet]; });
      card.hidden = !keep;
      if (keep) count += 1;
    });
    shown.textContent = count + " of " + cards.length + " episodes";
    document.body.dataset.shown = String(count);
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
    var values = Object.create(null);  // no inherited keys: "#__proto__=x" is a key like any other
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
    select.addEventListener("change", function () { toFragment(); render(); });
  });
  window.addEventListener("hashchange", function () { fromFragment(); render(); });
  fromFragment();
  render();
})();
