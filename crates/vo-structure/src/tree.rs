//! The module tree of one crate target (a `lib.rs`, `main.rs` or `bin/` root), read with syn:
//! per module its file, its child modules, the names it defines, the names its `use`s bind,
//! and every path its production code names that may lead into another module.
//!
//! Production code is everything but the items marked `#[test]`, `#[cfg(test)]` or
//! `#[cfg(all(test, …))]` (and the modules and files such an item declares).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use proc_macro2::{Spacing, TokenStream, TokenTree};
use quote::ToTokens;
use syn::visit::Visit;
use syn::{Attribute, Item, Meta, UseTree};

/// Index of a module in [`Tree::modules`].
pub(crate) type ModId = usize;

/// What a `use` binds in its module.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Binding {
    /// One name (the last segment, or its `as` rename).
    Name(String),
    /// Every public name of the module the path names (`use a::*`).
    Glob,
}

/// A module-level `use`, one leaf of its tree.
#[derive(Debug, Clone)]
pub(crate) struct UseEntry {
    /// The full path, `self` leaves folded into their module's path.
    pub segments: Vec<String>,
    /// What it binds.
    pub binding: Binding,
}

impl UseEntry {
    /// A glob import, `use a::*`.
    pub fn is_glob(&self) -> bool {
        self.binding == Binding::Glob
    }
}

/// A path to resolve: a `use` leaf or a path in code.
#[derive(Debug, Clone)]
pub(crate) struct PathRef {
    /// Its segments (generic arguments left out).
    pub segments: Vec<String>,
    /// Its line.
    pub line: usize,
    /// A `use` path (resolved from any first segment) rather than a path in code (resolved
    /// from `crate`, `self`, `super`, a child module, or a name only a glob import brings in: a
    /// code path through a name a `use` imports by name adds nothing to that `use`).
    pub is_use: bool,
}

impl PathRef {
    /// The path as written, `::`-separated.
    pub fn text(&self) -> String {
        self.segments.join("::")
    }
}

/// One module: a file, or an inline `mod x { … }` in one.
#[derive(Debug)]
pub(crate) struct Module {
    /// The file it is in.
    pub file: PathBuf,
    /// Where its `mod x;` children's files are looked up.
    pub dir: PathBuf,
    /// The module it is declared in (`None` for the crate root).
    pub parent: Option<ModId>,
    /// Its child modules by name.
    pub children: BTreeMap<String, ModId>,
    /// Names of the items it defines (types, functions, traits, constants, macros, …).
    pub defs: BTreeSet<String>,
    /// Its module-level `use`s.
    pub uses: Vec<UseEntry>,
    /// The paths its production code names.
    pub refs: Vec<PathRef>,
}

/// A production source file with its size.
#[derive(Debug, Clone)]
pub(crate) struct SourceFile {
    /// The file.
    pub path: PathBuf,
    /// Lines outside top-level test items.
    pub production_lines: usize,
}

/// The module tree of one crate target.
#[derive(Debug, Default)]
pub(crate) struct Tree {
    /// The modules; 0 is the crate root.
    pub modules: Vec<Module>,
    /// The files, in the order they were read.
    pub files: Vec<SourceFile>,
    /// Files that could not be read or parsed, declarations without a file.
    pub problems: Vec<String>,
}

impl Tree {
    /// Reads the tree whose root is `root_file`.
    pub fn load(root_file: &Path) -> Tree {
        let mut tree = Tree::default();
        let dir = root_file.parent().unwrap_or(Path::new("")).to_path_buf();
        tree.load_file(root_file, dir, None, None);
        tree
    }

    fn new_module(&mut self, file: PathBuf, dir: PathBuf, parent: Option<ModId>) -> ModId {
        self.modules.push(Module {
            file,
            dir,
            parent,
            children: BTreeMap::new(),
            defs: BTreeSet::new(),
            uses: Vec::new(),
            refs: Vec::new(),
        });
        self.modules.len() - 1
    }

    /// Reads `file` as a module named `name` under `parent` (the root without one).
    fn load_file(
        &mut self,
        file: &Path,
        dir: PathBuf,
        parent: Option<ModId>,
        name: Option<&str>,
    ) -> Option<ModId> {
        if self.files.iter().any(|f| f.path == file) {
            self.problems
                .push(format!("{}: declared as a module twice", file.display()));
            return None;
        }
        let text = match std::fs::read_to_string(file) {
            Ok(t) => t,
            Err(e) => {
                self.problems.push(format!("{}: {e}", file.display()));
                return None;
            }
        };
        let parsed = match syn::parse_file(&text) {
            Ok(p) => p,
            Err(e) => {
                let at = e.span().start();
                self.problems
                    .push(format!("{}:{}: not parsed: {e}", file.display(), at.line));
                return None;
            }
        };
        let id = self.new_module(file.to_path_buf(), dir, parent);
        if let (Some(p), Some(n)) = (parent, name) {
            self.modules[p].children.insert(n.to_string(), id);
        }
        self.files.push(SourceFile {
            path: file.to_path_buf(),
            production_lines: production_lines(&text, &parsed.items),
        });
        self.load_items(id, &parsed.items);
        Some(id)
    }

    fn load_items(&mut self, id: ModId, items: &[Item]) {
        for item in items {
            if is_test_only(item_attrs(item)) {
                continue;
            }
            match item {
                Item::Mod(m) => {
                    let name = m.ident.to_string();
                    match &m.content {
                        Some((_, inner)) => {
                            let file = self.modules[id].file.clone();
                            let dir = self.modules[id].dir.join(&name);
                            let child = self.new_module(file, dir, Some(id));
                            self.modules[id].children.insert(name, child);
                            self.load_items(child, inner);
                        }
                        None => self.load_child_file(id, &name, &m.attrs),
                    }
                }
                Item::Use(u) => {
                    if u.leading_colon.is_some() {
                        continue;
                    }
                    let mut leaves = Vec::new();
                    flatten_use(&u.tree, &mut Vec::new(), &mut leaves);
                    let public = !matches!(u.vis, syn::Visibility::Inherited);
                    let module = &mut self.modules[id];
                    for (segments, binding, line) in leaves {
                        // A private glob imports only the names the module's code uses: those
                        // paths are resolved through it. A public one re-exports everything.
                        if public || binding != Binding::Glob {
                            module.refs.push(PathRef {
                                segments: segments.clone(),
                                line,
                                is_use: true,
                            });
                        }
                        module.uses.push(UseEntry { segments, binding });
                    }
                }
                _ => {
                    if let Some(name) = defined_name(item) {
                        self.modules[id].defs.insert(name);
                    }
                    let mut collector = PathCollector {
                        refs: &mut self.modules[id].refs,
                        locals: Vec::new(),
                    };
                    collector.visit_item(item);
                }
            }
        }
    }

    /// `mod name;` in module `id`: `name.rs` or `name/mod.rs` in its folder, or `#[path]`.
    fn load_child_file(&mut self, id: ModId, name: &str, attrs: &[Attribute]) {
        let dir = self.modules[id].dir.clone();
        let explicit = attrs.iter().find_map(|a| match &a.meta {
            Meta::NameValue(nv) if nv.path.is_ident("path") => match &nv.value {
                syn::Expr::Lit(syn::ExprLit {
                    lit: syn::Lit::Str(s),
                    ..
                }) => Some(s.value()),
                _ => None,
            },
            _ => None,
        });
        let (file, child_dir) = match explicit {
            Some(p) => {
                let base = self.modules[id]
                    .file
                    .parent()
                    .unwrap_or(Path::new(""))
                    .to_path_buf();
                let file = base.join(p);
                let child_dir = file.parent().unwrap_or(Path::new("")).to_path_buf();
                (file, child_dir)
            }
            None => {
                let flat = dir.join(format!("{name}.rs"));
                let nested = dir.join(name).join("mod.rs");
                if flat.is_file() {
                    (flat, dir.join(name))
                } else if nested.is_file() {
                    (nested, dir.join(name))
                } else {
                    self.problems.push(format!(
                        "{}: `mod {name};` has neither {} nor {}",
                        self.modules[id].file.display(),
                        flat.display(),
                        nested.display()
                    ));
                    return;
                }
            }
        };
        self.load_file(&file, child_dir, Some(id), Some(name));
    }
}

/// The attributes of an item.
fn item_attrs(item: &Item) -> &[Attribute] {
    match item {
        Item::Const(i) => &i.attrs,
        Item::Enum(i) => &i.attrs,
        Item::ExternCrate(i) => &i.attrs,
        Item::Fn(i) => &i.attrs,
        Item::ForeignMod(i) => &i.attrs,
        Item::Impl(i) => &i.attrs,
        Item::Macro(i) => &i.attrs,
        Item::Mod(i) => &i.attrs,
        Item::Static(i) => &i.attrs,
        Item::Struct(i) => &i.attrs,
        Item::Trait(i) => &i.attrs,
        Item::TraitAlias(i) => &i.attrs,
        Item::Type(i) => &i.attrs,
        Item::Union(i) => &i.attrs,
        Item::Use(i) => &i.attrs,
        _ => &[],
    }
}

/// The name an item defines in its module's namespace.
fn defined_name(item: &Item) -> Option<String> {
    let ident = match item {
        Item::Const(i) => &i.ident,
        Item::Enum(i) => &i.ident,
        Item::ExternCrate(i) => i.rename.as_ref().map(|(_, r)| r).unwrap_or(&i.ident),
        Item::Fn(i) => &i.sig.ident,
        Item::Macro(i) => i.ident.as_ref()?,
        Item::Static(i) => &i.ident,
        Item::Struct(i) => &i.ident,
        Item::Trait(i) => &i.ident,
        Item::TraitAlias(i) => &i.ident,
        Item::Type(i) => &i.ident,
        Item::Union(i) => &i.ident,
        _ => return None,
    };
    Some(ident.to_string())
}

/// Whether the attributes make an item test-only: `#[test]`, `#[cfg(test)]` or
/// `#[cfg(all(…, test, …))]`.
pub(crate) fn is_test_only(attrs: &[Attribute]) -> bool {
    attrs.iter().any(|a| {
        if a.path().is_ident("test") {
            return true;
        }
        if !a.path().is_ident("cfg") {
            return false;
        }
        a.parse_args::<Meta>().is_ok_and(|m| cfg_needs_test(&m))
    })
}

/// Whether a `cfg` predicate holds only under `test`.
fn cfg_needs_test(meta: &Meta) -> bool {
    match meta {
        Meta::Path(p) => p.is_ident("test"),
        Meta::List(l) if l.path.is_ident("all") => l
            .parse_args_with(syn::punctuated::Punctuated::<Meta, syn::Token![,]>::parse_terminated)
            .is_ok_and(|list| list.iter().any(cfg_needs_test)),
        _ => false,
    }
}

/// The leaves of a `use` tree: (full path, binding, line of the leaf).
fn flatten_use(
    tree: &UseTree,
    prefix: &mut Vec<String>,
    out: &mut Vec<(Vec<String>, Binding, usize)>,
) {
    match tree {
        UseTree::Path(p) => {
            prefix.push(p.ident.to_string());
            flatten_use(&p.tree, prefix, out);
            prefix.pop();
        }
        UseTree::Name(n) => {
            let line = n.ident.span().start().line;
            if n.ident == "self" {
                if let Some(last) = prefix.last() {
                    out.push((prefix.clone(), Binding::Name(last.clone()), line));
                }
            } else {
                let mut path = prefix.clone();
                path.push(n.ident.to_string());
                out.push((path, Binding::Name(n.ident.to_string()), line));
            }
        }
        UseTree::Rename(r) => {
            let line = r.ident.span().start().line;
            let mut path = prefix.clone();
            if r.ident != "self" {
                path.push(r.ident.to_string());
            }
            out.push((path, Binding::Name(r.rename.to_string()), line));
        }
        UseTree::Glob(g) => {
            let line = g.star_token.spans[0].start().line;
            out.push((prefix.clone(), Binding::Glob, line));
        }
        UseTree::Group(g) => {
            for t in &g.items {
                flatten_use(t, prefix, out);
            }
        }
    }
}

/// Collects the paths of an item's production code: its paths (single names included, for the
/// names a glob import brings in), the `use`s inside function bodies, and the names and
/// `a::b` sequences in macro arguments.
struct PathCollector<'a> {
    refs: &'a mut Vec<PathRef>,
    /// The names bound in the functions (and impls) being visited: their parameters, every
    /// pattern's bindings, their generic parameters. A single name among them is a local, not
    /// an item.
    locals: Vec<BTreeSet<String>>,
}

impl PathCollector<'_> {
    fn push(&mut self, segments: Vec<String>, line: usize, is_use: bool) {
        if segments.len() == 1 && self.locals.iter().any(|l| l.contains(&segments[0])) {
            return;
        }
        self.refs.push(PathRef {
            segments,
            line,
            is_use,
        });
    }

    /// Visits `node` with the names it binds as locals.
    fn scoped(&mut self, bound: BTreeSet<String>, visit: impl FnOnce(&mut Self)) {
        self.locals.push(bound);
        visit(self);
        self.locals.pop();
    }
}

/// The names a function, closure or impl binds: pattern bindings and generic parameters.
#[derive(Default)]
struct Bindings(BTreeSet<String>);

impl<'ast> Visit<'ast> for Bindings {
    fn visit_pat_ident(&mut self, p: &'ast syn::PatIdent) {
        self.0.insert(p.ident.to_string());
        syn::visit::visit_pat_ident(self, p);
    }

    fn visit_generic_param(&mut self, g: &'ast syn::GenericParam) {
        match g {
            syn::GenericParam::Type(t) => {
                self.0.insert(t.ident.to_string());
            }
            syn::GenericParam::Const(c) => {
                self.0.insert(c.ident.to_string());
            }
            syn::GenericParam::Lifetime(_) => {}
        }
        syn::visit::visit_generic_param(self, g);
    }

    // Nested items bind their own names.
    fn visit_item(&mut self, _: &'ast Item) {}
}

fn bindings_of(visit: impl FnOnce(&mut Bindings)) -> BTreeSet<String> {
    let mut b = Bindings::default();
    visit(&mut b);
    b.0
}

impl<'ast> Visit<'ast> for PathCollector<'_> {
    // Doc comments, derives and other attributes name no module of the crate.
    fn visit_attribute(&mut self, _: &'ast Attribute) {}

    // `pub(in crate::a)` restricts who sees an item; it imports nothing.
    fn visit_visibility(&mut self, _: &'ast syn::Visibility) {}

    fn visit_item(&mut self, item: &'ast Item) {
        if is_test_only(item_attrs(item)) {
            return;
        }
        // An item inside a function does not see the function's locals.
        let outer = std::mem::take(&mut self.locals);
        match item {
            Item::Fn(f) => {
                let bound = bindings_of(|b| b.visit_item_fn(f));
                self.scoped(bound, |c| syn::visit::visit_item(c, item));
            }
            Item::Impl(i) => {
                let bound = bindings_of(|b| b.visit_generics(&i.generics));
                self.scoped(bound, |c| syn::visit::visit_item(c, item));
            }
            Item::Trait(t) => {
                let bound = bindings_of(|b| b.visit_generics(&t.generics));
                self.scoped(bound, |c| syn::visit::visit_item(c, item));
            }
            Item::Struct(_) | Item::Enum(_) | Item::Union(_) | Item::Type(_) => {
                let generics = match item {
                    Item::Struct(i) => &i.generics,
                    Item::Enum(i) => &i.generics,
                    Item::Union(i) => &i.generics,
                    Item::Type(i) => &i.generics,
                    _ => unreachable!(),
                };
                let bound = bindings_of(|b| b.visit_generics(generics));
                self.scoped(bound, |c| syn::visit::visit_item(c, item));
            }
            _ => syn::visit::visit_item(self, item),
        }
        self.locals = outer;
    }

    fn visit_impl_item_fn(&mut self, f: &'ast syn::ImplItemFn) {
        let bound = bindings_of(|b| b.visit_impl_item_fn(f));
        self.scoped(bound, |c| syn::visit::visit_impl_item_fn(c, f));
    }

    fn visit_trait_item_fn(&mut self, f: &'ast syn::TraitItemFn) {
        let bound = bindings_of(|b| b.visit_trait_item_fn(f));
        self.scoped(bound, |c| syn::visit::visit_trait_item_fn(c, f));
    }

    fn visit_expr_closure(&mut self, closure: &'ast syn::ExprClosure) {
        let bound = bindings_of(|b| b.visit_expr_closure(closure));
        self.scoped(bound, |c| syn::visit::visit_expr_closure(c, closure));
    }

    fn visit_impl_item(&mut self, item: &'ast syn::ImplItem) {
        let attrs: &[Attribute] = match item {
            syn::ImplItem::Const(i) => &i.attrs,
            syn::ImplItem::Fn(i) => &i.attrs,
            syn::ImplItem::Type(i) => &i.attrs,
            syn::ImplItem::Macro(i) => &i.attrs,
            _ => &[],
        };
        if !is_test_only(attrs) {
            syn::visit::visit_impl_item(self, item);
        }
    }

    fn visit_item_use(&mut self, u: &'ast syn::ItemUse) {
        if u.leading_colon.is_some() {
            return;
        }
        let mut leaves = Vec::new();
        flatten_use(&u.tree, &mut Vec::new(), &mut leaves);
        for (segments, _, line) in leaves {
            self.push(segments, line, true);
        }
    }

    fn visit_path(&mut self, path: &'ast syn::Path) {
        if path.leading_colon.is_none() {
            let segments = path.segments.iter().map(|s| s.ident.to_string()).collect();
            let line = path.segments[0].ident.span().start().line;
            self.push(segments, line, false);
        }
        syn::visit::visit_path(self, path);
    }

    fn visit_macro(&mut self, mac: &'ast syn::Macro) {
        syn::visit::visit_macro(self, mac);
        scan_tokens(mac.tokens.clone(), self);
    }
}

/// Names and `a::b::c` sequences in a macro's tokens (not preceded by `::`, `.` or `$`).
fn scan_tokens(tokens: TokenStream, out: &mut PathCollector<'_>) {
    let toks: Vec<TokenTree> = tokens.into_iter().collect();
    let colons = |j: usize| {
        matches!((toks.get(j), toks.get(j + 1)),
            (Some(TokenTree::Punct(a)), Some(TokenTree::Punct(b)))
                if a.as_char() == ':' && a.spacing() == Spacing::Joint && b.as_char() == ':')
    };
    let mut i = 0;
    while i < toks.len() {
        match &toks[i] {
            TokenTree::Group(g) => {
                scan_tokens(g.stream(), out);
                i += 1;
            }
            TokenTree::Ident(first) => {
                let after_prefix = (i >= 2 && colons(i - 2))
                    || matches!(i.checked_sub(1).and_then(|k| toks.get(k)),
                        Some(TokenTree::Punct(p)) if p.as_char() == '$' || p.as_char() == '.');
                let mut segments = vec![first.to_string()];
                let mut j = i + 1;
                while colons(j) {
                    match toks.get(j + 2) {
                        Some(TokenTree::Ident(next)) => {
                            segments.push(next.to_string());
                            j += 3;
                        }
                        _ => break,
                    }
                }
                if !after_prefix {
                    out.push(segments, first.span().start().line, false);
                }
                i = j.max(i + 1);
            }
            _ => i += 1,
        }
    }
}

/// Lines of `text` outside its top-level test items (their attributes and doc comments
/// included).
fn production_lines(text: &str, items: &[Item]) -> usize {
    let total = text.lines().count();
    let mut test_lines = BTreeSet::new();
    for item in items.iter().filter(|i| is_test_only(item_attrs(i))) {
        if let Some((first, last)) = line_range(item.to_token_stream()) {
            test_lines.extend(first..=last);
        }
    }
    total.saturating_sub(test_lines.len())
}

/// The first and last line the tokens span.
fn line_range(tokens: TokenStream) -> Option<(usize, usize)> {
    let mut range: Option<(usize, usize)> = None;
    let mut note = |first: usize, last: usize| {
        range = Some(match range {
            None => (first, last),
            Some((a, b)) => (a.min(first), b.max(last)),
        });
    };
    for t in tokens {
        match &t {
            TokenTree::Group(g) => {
                note(g.span_open().start().line, g.span_close().end().line);
            }
            other => {
                let s = other.span();
                note(s.start().line, s.end().line);
            }
        }
    }
    range
}
