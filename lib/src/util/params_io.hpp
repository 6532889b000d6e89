// Private: the one way ccap names its enums and serialises a parameter struct (PretrackParams, SnapParams;
// usable for SolveOptions): a table of fields, each with its file name, read and written in table order, as
// opencv_contrib's EdgeDrawing::Params reads and writes itself field by field.
#ifndef CCAP_SRC_UTIL_PARAMS_IO_HPP
#define CCAP_SRC_UTIL_PARAMS_IO_HPP

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <opencv2/ccap/error.hpp>
#include <opencv2/ccap/files.hpp>

namespace cv {
namespace ccap {
namespace detail {

//! One spelling of an enum value. The first spelling of a value is its name; later ones are also accepted.
template <class E>
struct EnumSpelling {
    E value;
    const char* name;
};

template <class E, std::size_t N>
std::string enumName(const EnumSpelling<E> (&spellings)[N], E value) {
    for (const auto& s : spellings)
        if (s.value == value) return s.name;
    return spellings[0].name;
}

//! The names, in table order, as an error message lists them ("paper, mb").
template <class E, std::size_t N>
std::string enumNames(const EnumSpelling<E> (&spellings)[N]) {
    std::string out;
    for (std::size_t i = 0; i < N; ++i) {
        bool alias = false;
        for (std::size_t k = 0; k < i; ++k) alias = alias || spellings[k].value == spellings[i].value;
        if (!alias) out += (out.empty() ? "" : ", ") + std::string(spellings[i].name);
    }
    return out;
}

//! The value spelled @p name; InputError(@p file, @p where, "unknown WHAT 'name' (names)") otherwise.
template <class E, std::size_t N>
E parseEnum(const EnumSpelling<E> (&spellings)[N], const std::string& name, const std::string& file,
            const std::string& where, const std::string& what) {
    for (const auto& s : spellings)
        if (name == s.name) return s.value;
    throw InputError(file, where, "unknown " + what + " '" + name + "' (" + enumNames(spellings) + ")");
}

//! The same, as InputError(@p option, "", ...).
template <class E, std::size_t N>
E parseEnum(const EnumSpelling<E> (&spellings)[N], const std::string& name, const std::string& option,
            const std::string& what) {
    return parseEnum(spellings, name, option, "", what);
}

/** @brief The fields of a parameter struct @p P by their file names: write() puts every field into a JSON
object in table order, read() takes every field a JSON object holds (InputError(@p file, "/name") on a value
of the wrong type or out of range), set() takes one field from text (a command line's NAME=VALUE). */
template <class P>
class ParamTable {
public:
    //! A real field; values below @p lowest are refused.
    ParamTable& real(const char* name, double P::*member, double lowest = 0) {
        fields_.push_back({name, [member](const P& p) { return Json(p.*member); },
                           [member, lowest](P& p, double v, bool, const Fail& fail) {
                               if (v < lowest) fail(lowest == 0 ? "must not be negative" : "is below the lowest value");
                               p.*member = v;
                           },
                           Kind::Real});
        return *this;
    }
    //! A real field inside the struct field @p member (a second name for a value a group also writes).
    template <class S>
    ParamTable& real(const char* name, S P::*member, double S::*field, double lowest = 0) {
        fields_.push_back({name, [member, field](const P& p) { return Json((p.*member).*field); },
                           [member, field, lowest](P& p, double v, bool, const Fail& fail) {
                               if (v < lowest) fail(lowest == 0 ? "must not be negative" : "is below the lowest value");
                               (p.*member).*field = v;
                           },
                           Kind::Real});
        return *this;
    }
    //! A whole-number field; values below @p lowest are refused.
    ParamTable& integer(const char* name, int P::*member, int lowest) {
        fields_.push_back({name, [member](const P& p) { return Json(p.*member); },
                           [member, lowest](P& p, double v, bool, const Fail& fail) {
                               if (v != std::floor(v) || v < lowest)
                                   fail("needs a whole number >= " + std::to_string(lowest));
                               p.*member = int(v);
                           },
                           Kind::Integer});
        return *this;
    }
    //! A list of real fields (a JSON array; on a command line comma-separated); values below @p lowest are refused.
    ParamTable& reals(const char* name, std::vector<double> P::*member, double lowest = 0) {
        fields_.push_back({name, [member](const P& p) { return Json(p.*member); }, nullptr, Kind::Reals});
        lists_.push_back([member, lowest](P& p, const std::vector<double>& v, const Fail& fail) {
            for (double x : v)
                if (x < lowest) fail(lowest == 0 ? "must not be negative" : "is below the lowest value");
            p.*member = v;
        });
        fields_.back().choice = lists_.size() - 1;
        return *this;
    }
    //! A struct field written as a JSON object by its own table (read only; set() leaves it to its own option).
    template <class S>
    ParamTable& group(const char* name, S P::*member, const ParamTable<S>& sub) {
        fields_.push_back({name,
                           [member, &sub](const P& p) {
                               Json j = Json::object();
                               sub.write(p.*member, j);
                               return j;
                           },
                           nullptr, Kind::Group});
        groups_.push_back([member, &sub](P& p, const Json& j, const std::string& file, const std::string& at) {
            sub.read(p.*member, j, file, at);
        });
        fields_.back().choice = groups_.size() - 1;
        return *this;
    }
    //! The field added last is written only where @p when holds (it is read and set whenever given).
    ParamTable& onlyIf(std::function<bool(const P&)> when) {
        fields_.back().when = std::move(when);
        return *this;
    }
    ParamTable& flag(const char* name, bool P::*member) {
        fields_.push_back({name, [member](const P& p) { return Json(p.*member); },
                           [member](P& p, double, bool b, const Fail&) { p.*member = b; }, Kind::Flag});
        return *this;
    }
    /** A retired switch: written as @p value so that the files stay as they were; read and set accept only that
    value (@p why says where its measurements are). */
    ParamTable& fixed(const char* name, Json value, const char* why) {
        fields_.push_back({name, [value](const P&) { return value; }, nullptr, Kind::Fixed, 0, value, why});
        return *this;
    }
    //! An enum field, written as its name.
    template <class E, std::size_t N>
    ParamTable& choice(const char* name, E P::*member, const EnumSpelling<E> (&spellings)[N], const char* what) {
        // The spelling tables are static: the references stay valid.
        choices_.push_back([member, &spellings, what](P& p, const std::string& text, const std::string& option) {
            p.*member = parseEnum(spellings, text, option, what);
        });
        fields_.push_back({name, [member, &spellings](const P& p) { return Json(enumName(spellings, p.*member)); },
                           nullptr, Kind::Choice, choices_.size() - 1});
        return *this;
    }

    void write(const P& p, Json& j) const {
        for (const Field& f : fields_)
            if (!f.when || f.when(p)) j[f.name] = f.get(p);
    }

    //! @p at: the JSON pointer of the object @p j in @p file, for the messages.
    void read(P& p, const Json& j, const std::string& file, const std::string& at = "") const {
        for (const Field& f : fields_) {
            if (!j.contains(f.name)) continue;
            const Json& v = j.at(f.name);
            const std::string where = at + "/" + f.name;
            auto fail = [&](const std::string& why) { throw InputError(file, where, why); };
            if (f.kind == Kind::Group) {
                if (!v.is_object()) fail("needs an object");
                groups_[f.choice](p, v, file, where);
            } else if (f.kind == Kind::Reals) {
                if (!v.is_array()) fail("needs a list of numbers");
                std::vector<double> list;
                for (const Json& x : v) {
                    if (!x.is_number()) fail("needs a list of numbers");
                    list.push_back(x.template get<double>());
                }
                lists_[f.choice](p, list, fail);
            } else if (f.kind == Kind::Fixed) {
                if (v != f.value) fail(std::string("only ") + f.value.dump() + ": " + f.why);
            } else if (f.kind == Kind::Choice) {
                if (!v.is_string()) fail("needs a name");
                choices_[f.choice](p, v.template get<std::string>(), file);
            } else if (f.kind == Kind::Flag) {
                if (!v.is_boolean()) fail("needs true or false");
                f.put(p, 0, v.template get<bool>(), fail);
            } else {
                if (!v.is_number()) fail("needs a number");
                f.put(p, v.template get<double>(), false, fail);
            }
        }
    }

    /** @brief Sets the field @p name from @p value (booleans: true, false, 1, 0); false when there is no such
    field. A bad value is InputError("option", @p option, "'name=value': why"). */
    bool set(P& p, const std::string& name, const std::string& value, const std::string& option) const {
        for (const Field& f : fields_) {
            if (name != f.name) continue;
            const std::string what = name + "=" + value;
            auto fail = [&](const std::string& why) { throw InputError("option", option, "'" + what + "': " + why); };
            if (f.kind == Kind::Fixed) {
                // The value it always had, spelled as the file spells it or as a number or 0 / 1.
                double v = 0;
                const bool same = value == f.value.dump() ||
                                  (f.value.is_boolean() && value == (f.value == Json(true) ? "1" : "0")) ||
                                  (f.value.is_number() && parseFiniteNumber(value, v) && Json(v) == f.value);
                if (!same) fail(std::string("only ") + f.value.dump() + ": " + f.why);
            } else if (f.kind == Kind::Choice) {
                choices_[f.choice](p, value, option);
            } else if (f.kind == Kind::Group) {
                fail("not settable by name");
            } else if (f.kind == Kind::Reals) {
                std::vector<double> list;
                size_t begin = 0;
                while (begin <= value.size()) {
                    const size_t comma = std::min(value.find(',', begin), value.size());
                    double v = 0;
                    if (!parseFiniteNumber(value.substr(begin, comma - begin), v)) fail("needs comma-separated numbers");
                    list.push_back(v);
                    begin = comma + 1;
                }
                lists_[f.choice](p, list, fail);
            } else if (f.kind == Kind::Flag) {
                if (value == "true" || value == "1") f.put(p, 0, true, fail);
                else if (value == "false" || value == "0") f.put(p, 0, false, fail);
                else fail("needs true or false");
            } else {
                double v = 0;
                if (!parseFiniteNumber(value, v)) fail("the value is not a number");
                f.put(p, v, false, fail);
            }
            return true;
        }
        return false;
    }

    //! The field names, comma-separated, in table order.
    std::string names() const {
        std::string out;
        for (const Field& f : fields_) out += (out.empty() ? "" : ", ") + std::string(f.name);
        return out;
    }

private:
    enum class Kind { Real, Integer, Flag, Choice, Fixed, Reals, Group };
    using Fail = std::function<void(const std::string&)>;
    struct Field {
        const char* name;
        std::function<Json(const P&)> get;
        std::function<void(P&, double, bool, const Fail&)> put;
        Kind kind;
        std::size_t choice = 0;   // index into choices_, lists_ or groups_ by kind
        Json value = nullptr;     // Kind::Fixed
        const char* why = "";     // Kind::Fixed
        std::function<bool(const P&)> when = nullptr;  // written only where this holds (empty: always)
    };
    std::vector<Field> fields_;
    std::vector<std::function<void(P&, const std::string&, const std::string&)>> choices_;
    std::vector<std::function<void(P&, const std::vector<double>&, const Fail&)>> lists_;
    std::vector<std::function<void(P&, const Json&, const std::string&, const std::string&)>> groups_;
};

}  // namespace detail
}  // namespace ccap
}  // namespace cv

#endif
